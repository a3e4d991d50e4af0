"""Load an SB3 ``model.zip`` without unpickling anything it holds.

SB3 saves a model as a zip: ``data`` (JSON of the constructor arguments and
attributes; entries that JSON cannot hold are cloudpickled, base64-encoded under
a ``":serialized:"`` key) and ``*.pth`` files (the weights, loaded by SB3 2.9 with
``torch.load(..., weights_only=True)``, which refuses anything but tensors and
plain containers; see ``stable_baselines3/common/save_util.py``,
``load_from_zip_file``). The only code-running step is the cloudpickle of the
``":serialized:"`` entries, and SB3 skips it for every key given in
``custom_objects``.

:func:`safe_custom_objects` reads ``data`` with :mod:`zipfile` and :mod:`json` first
and supplies every serialized entry from trusted sources: the spaces are those of
the env (checked against the plain-text shape and bounds beside them in the
JSON), the policy class is the algorithm's ``policy_aliases`` entry for the
hyperparameters' ``policy``, the schedules are the interpreted hyperparameters
(constants, or ``lin_<value>``), the buffer classes SB3's defaults, the
attributes a load or resume overwrites anyway (``_last_obs``, ``ep_info_buffer``,
...) ``None``, and PPO-Lagrangian's multiplier is rebuilt from its
hyperparameters and the (plain JSON) history of its values (PPO-PID-Lagrangian's
with its controller state). A serialized entry
of any other name raises ``ValueError``: it is never unpickled.
:func:`load_model` passes them to ``<Algorithm>.load``.
"""

from __future__ import annotations

import json
import os
import zipfile
from typing import Any

import numpy as np

from fts_gym.evaluation.environments import make_env
from fts_gym.training.algorithms import algorithm
from fts_gym.training.hyperparams import interpret

#: ``data`` attributes that a load (``force_reset``) or a resume replaces before use.
RESET_ON_LOAD = (
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
    "action_noise",
)
#: Buffer classes: ``None`` makes SB3's ``_setup_model`` pick its default (``RolloutBuffer`` / ``ReplayBuffer``).
DEFAULT_CLASSES = ("rollout_buffer_class", "replay_buffer_class")
#: Schedules (or their inputs) taken from the interpreted hyperparameters, with SB3's defaults.
SCHEDULE_DEFAULTS: dict[str, Any] = {"learning_rate": 3e-4, "clip_range": 0.2, "clip_range_vf": None}


def zip_data(model_path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``data`` JSON of an SB3 ``model.zip``, parsed (nothing in it is deserialized).

    Raises
    ------
    ValueError
        The file is not a zip or has no readable ``data`` JSON.
    """
    try:
        with zipfile.ZipFile(model_path) as archive:
            data = json.loads(archive.read("data").decode())
    except (OSError, KeyError, zipfile.BadZipFile, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(
            f"model {str(model_path)!r} is not an SB3 model zip with a data JSON ({exc})"
        ) from None
    if not isinstance(data, dict):
        raise ValueError(f"model {str(model_path)!r}: its data JSON is not a mapping")
    return data


def serialized_keys(data: dict[str, Any]) -> list[str]:
    """The entries of a ``data`` JSON that SB3 would cloudpickle-load."""
    return [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]


def _check_space(name: str, saved: dict[str, Any], space: Any, where: str) -> None:
    """The env's Box must have the shape and bounds the JSON records in plain text beside the pickle."""
    shape = saved.get("_shape")
    if shape is None or tuple(shape) != tuple(space.shape):
        raise ValueError(f"{where}: {name} has shape {shape!r} in the model, {tuple(space.shape)} in the env")
    for bound in ("low", "high"):
        text = saved.get(bound)
        if isinstance(text, str):
            values = np.array(text.strip("[]").split(), dtype=np.float64).reshape(space.shape)
            if not np.array_equal(values, np.asarray(getattr(space, bound), dtype=np.float64)):
                raise ValueError(f"{where}: {name}.{bound} is {text} in the model, not the env's")


def _multiplier(data: dict[str, Any], kwargs: dict[str, Any]) -> Any:
    """PPO-Lagrangian's multiplier from its hyperparameters, at the last value of its JSON history."""
    from fts_gym.training.lagrangian import DEFAULT_LAGRANGIAN_LR, LagrangeMultiplier

    multiplier = LagrangeMultiplier(
        kwargs.get("cost_budget", 0.0),
        kwargs.get("lagrangian_lr", DEFAULT_LAGRANGIAN_LR),
        kwargs.get("lagrangian_init", 0.0),
        kwargs.get("lagrangian_upper"),
        kwargs.get("lagrangian_optimizer", "sgd"),
    )
    history = data.get("multiplier_history")
    if isinstance(history, list) and history:
        multiplier.restore(history[-1])
    return multiplier


def _is_pid(algo_class: Any) -> bool:
    """Whether ``algo_class`` is PPO-PID-Lagrangian (or a subclass of it)."""
    from fts_gym.training.pid_lagrangian import PPOPIDLagrangian

    return isinstance(algo_class, type) and issubclass(algo_class, PPOPIDLagrangian)


def _pid_multiplier(data: dict[str, Any], kwargs: dict[str, Any]) -> Any:
    """PPO-PID-Lagrangian's multiplier from its hyperparameters, in the state of the last JSON history entry."""
    from fts_gym.training.pid_lagrangian import pid_multiplier_from_hyperparams

    multiplier = pid_multiplier_from_hyperparams(kwargs)
    history = data.get("multiplier_history")
    if isinstance(history, list) and history:
        multiplier.restore(history[-1])
    return multiplier


def _trusted_value(key: str, data: dict[str, Any], algo_class: Any, hp: Any, spaces: dict[str, Any]) -> Any:
    """The stand-in of one serialized entry, or ``KeyError`` when there is none."""
    kwargs = hp.algo_kwargs
    if key in spaces:
        return spaces[key]
    if key == "policy_class":
        policy = kwargs.get("policy", "MlpPolicy")
        if not isinstance(policy, str) or policy not in algo_class.policy_aliases:
            raise KeyError(key)
        return algo_class.policy_aliases[policy]
    if key in RESET_ON_LOAD or key in DEFAULT_CLASSES:
        return None
    if key == "lr_schedule":  # rebuilt from learning_rate by _setup_model
        return kwargs.get("learning_rate", SCHEDULE_DEFAULTS["learning_rate"])
    if key in SCHEDULE_DEFAULTS:
        return kwargs.get(key, SCHEDULE_DEFAULTS[key])
    if key == "train_freq":  # SAC's _setup_model converts an int or (k, "step") to TrainFreq
        return kwargs.get("train_freq", 1)
    if key == "multiplier":
        return _pid_multiplier(data, kwargs) if _is_pid(algo_class) else _multiplier(data, kwargs)
    if key == "policy_kwargs":  # serialized when it holds a class (activation_fn=nn.Tanh)
        return _policy_kwargs(data[key], kwargs.get("policy_kwargs") or {})
    raise KeyError(key)


def _policy_kwargs(saved: dict[str, Any], interpreted: dict[str, Any]) -> dict[str, Any]:
    """The hyperparameters' ``policy_kwargs``, checked against the plain text SB3 saves beside the pickle.

    SB3 writes each entry of a serialized dict beside it: as JSON where it can
    (``net_arch``), else as its ``str`` (``"<class 'torch.nn.modules.activation.Tanh'>"``).
    An entry that differs (or is missing from either side) raises ``KeyError``,
    so a model is never loaded with a network other than the one it was saved with.
    """
    plain = {k: v for k, v in saved.items() if not k.startswith(":")}
    if set(plain) != set(interpreted):
        raise KeyError("policy_kwargs")
    for name, value in interpreted.items():
        expected = plain[name]
        if isinstance(value, type):
            if expected != str(value):
                raise KeyError("policy_kwargs")
        elif json.loads(json.dumps(_json_form(value))) != expected:
            raise KeyError("policy_kwargs")
    return dict(interpreted)


def _json_form(value: Any) -> Any:
    """``value`` as SB3's ``data`` JSON holds it (tuples become lists)."""
    if isinstance(value, dict):
        return {k: _json_form(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_form(v) for v in value]
    return value


def safe_custom_objects(
    model_path: str | os.PathLike[str],
    algo: str,
    hp: Any,
    observation_space: Any,
    action_space: Any,
) -> dict[str, Any]:
    """``custom_objects`` for ``<Algorithm>.load`` that replace every serialized entry of ``model_path``.

    Parameters
    ----------
    model_path : path-like
        The ``model.zip``.
    algo : str
        Its algorithm (:data:`fts_gym.training.algorithms.ALGORITHMS`).
    hp : Hyperparams
        The run's interpreted hyperparameters (:func:`fts_gym.training.hyperparams.interpret`).
    observation_space, action_space : gymnasium.spaces.Box
        The env's spaces.

    Raises
    ------
    ValueError
        A serialized entry has no trusted stand-in, or a space differs from the model's.
    """

    where = f"model {str(model_path)!r}"
    data = zip_data(model_path)
    algo_class = algorithm(algo).model_class()
    spaces = {"observation_space": observation_space, "action_space": action_space}
    objects: dict[str, Any] = {}
    for key in serialized_keys(data):
        if key in spaces:
            _check_space(key, data[key], spaces[key], where)
        try:
            objects[key] = _trusted_value(key, data, algo_class, hp, spaces)
        except KeyError:
            raise ValueError(
                f"{where}: serialized entry {key!r} has no trusted replacement; it is not unpickled "
                "(only models trained by fts-gym train load)"
            ) from None
    return objects


def load_model(
    model_path: str | os.PathLike[str],
    algo: str,
    hp: Any,
    observation_space: Any,
    action_space: Any,
    model_class: Any | None = None,
    **load_kwargs: Any,
) -> Any:
    """``<Algorithm>.load(model_path, custom_objects=...)`` with nothing of the zip unpickled.

    Parameters
    ----------
    model_path, algo, hp, observation_space, action_space
        As for :func:`safe_custom_objects`.
    model_class : type, optional
        The class to load with (default the algorithm's; training uses its budgeted subclass).
    **load_kwargs
        Passed to ``load`` (``env``, ``device``, ...).
    """

    cls = model_class if model_class is not None else algorithm(algo).model_class()
    objects = safe_custom_objects(model_path, algo, hp, observation_space, action_space)
    load_kwargs.setdefault("device", "cpu")
    return cls.load(str(model_path), custom_objects=objects, **load_kwargs)


def run_config(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """A run's ``config.json`` (env id, algo, env kwargs, raw hyperparameters); ``ValueError`` if unreadable."""
    path = os.path.join(os.fspath(run_dir), "config.json")
    try:
        with open(path, encoding="utf-8") as fh:
            config = json.load(fh)
    except (OSError, ValueError) as exc:
        raise ValueError(f"run {os.fspath(run_dir)!r}: config.json is unreadable ({exc})") from None
    if not isinstance(config, dict) or not isinstance(config.get("hyperparams"), dict):
        raise ValueError(f"run {os.fspath(run_dir)!r}: config.json has no 'hyperparams' mapping")
    return config


def load_run_model(run_dir: str | os.PathLike[str], model_path: str | os.PathLike[str] | None = None) -> Any:
    """The model of a run directory (its final ``model.zip``, or ``model_path`` such as a checkpoint's), loaded safely.

    The algorithm, env and hyperparameters are those of the run's ``config.json``.
    """

    config = run_config(run_dir)
    algo = config.get("algo", "ppo")
    hp = interpret(config["hyperparams"], where=f"hyperparameters of run {os.fspath(run_dir)!r}", algo=algo)
    env = make_env(config["env_id"], config.get("env_kwargs") or None)
    try:
        spaces = env.observation_space, env.action_space
    finally:
        env.close()
    path = model_path if model_path is not None else os.path.join(os.fspath(run_dir), "model.zip")
    return load_model(path, algo, hp, *spaces)


#: ``policy_kwargs`` classes an external zip may name (by the ``str`` SB3 saves beside the pickle):
#: module prefix -> the module whose attribute of that name is taken.
POLICY_KWARGS_MODULES = {
    "torch.nn.modules.activation.": "torch.nn",
    "torch.optim.": "torch.optim",
    "stable_baselines3.common.torch_layers.": "stable_baselines3.common.torch_layers",
}
#: Serialized entries an evaluation never reads: SB3's ``_setup_model`` rebuilds or ignores them.
INFERENCE_PLACEHOLDERS: dict[str, Any] = {
    "lr_schedule": 0.0,
    "learning_rate": 0.0,
    "clip_range": 0.2,
    "clip_range_vf": None,
    "train_freq": 1,
    "exploration_schedule": 0.0,
    "target_kl": None,
}


def _class_of_text(text: str, where: str) -> Any:
    """The class ``"<class 'torch.nn.modules.activation.Tanh'>"`` names, from :data:`POLICY_KWARGS_MODULES` only."""
    import importlib

    name = text.removeprefix("<class '").removesuffix("'>")
    for prefix, module in POLICY_KWARGS_MODULES.items():
        if name.startswith(prefix):
            found = getattr(importlib.import_module(module), name.rpartition(".")[2], None)
            if isinstance(found, type) and f"{found.__module__}.{found.__qualname__}" == name:
                return found
    raise ValueError(f"{where}: policy_kwargs names the class {name!r}, which is not loaded from a zip")


def _inference_policy_kwargs(saved: dict[str, Any], where: str) -> dict[str, Any]:
    """``policy_kwargs`` rebuilt from the plain text SB3 writes beside its pickle."""
    out: dict[str, Any] = {}
    for key, value in saved.items():
        if key.startswith(":"):
            continue
        out[key] = (
            _class_of_text(value, where) if isinstance(value, str) and value.startswith("<class ") else value
        )
    return out


def _policy_class(saved: dict[str, Any], algo_class: Any, where: str) -> Any:
    """The algorithm's ``policy_aliases`` class whose module (and ``__init__``) the plain text names."""
    module = saved.get("__module__")
    init = str(saved.get("__init__", ""))
    candidates = {cls for cls in algo_class.policy_aliases.values() if cls.__module__ == module}
    named = [cls for cls in candidates if init.startswith(f"<function {cls.__qualname__}.__init__")]
    if len(named) == 1:
        return named[0]
    if len(candidates) == 1:
        return candidates.pop()
    raise ValueError(
        f"{where}: its policy class (module {module!r}) is not one of {algo_class.__name__}'s "
        f"policies {sorted(algo_class.policy_aliases)}; custom policy classes are not loaded"
    )


def inference_custom_objects(
    model_path: str | os.PathLike[str], algo_class: Any, observation_space: Any, action_space: Any
) -> dict[str, Any]:
    """``custom_objects`` that replace every serialized entry of any SB3 zip, for evaluation only.

    Unlike :func:`safe_custom_objects` this needs no hyperparameter file, so it loads zips
    trained elsewhere (rl-zoo3, plain SB3 scripts): the spaces are the env's (checked against
    the zip's plain text), the policy class is the algorithm's own alias class the plain text
    names, ``policy_kwargs`` is rebuilt from its plain text (classes only from
    :data:`POLICY_KWARGS_MODULES`), and entries an evaluation never reads (schedules, buffers,
    the last observation) get placeholders (:data:`INFERENCE_PLACEHOLDERS`). The loaded model
    predicts; it must not be trained further.

    Raises
    ------
    ValueError
        A space differs from the env's, or a serialized entry has no stand-in (the message names it).
    """
    where = f"model {str(model_path)!r}"
    data = zip_data(model_path)
    spaces = {"observation_space": observation_space, "action_space": action_space}
    objects: dict[str, Any] = {}
    for key in serialized_keys(data):
        if key in spaces:
            _check_space(key, data[key], spaces[key], where)
            objects[key] = spaces[key]
        elif key == "policy_class":
            objects[key] = _policy_class(data[key], algo_class, where)
        elif key == "policy_kwargs":
            objects[key] = _inference_policy_kwargs(data[key], where)
        elif key in RESET_ON_LOAD or key in DEFAULT_CLASSES:
            objects[key] = None
        elif key in INFERENCE_PLACEHOLDERS:
            objects[key] = INFERENCE_PLACEHOLDERS[key]
        else:
            raise ValueError(
                f"{where}: serialized entry {key!r} has no trusted replacement; it is not unpickled"
            )
    return objects
