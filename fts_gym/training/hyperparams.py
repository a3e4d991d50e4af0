"""Read a task's hyperparameter file (rl-zoo3's keys, one entry per learner) and turn an entry into arguments.

A task's file (its record's ``hyperparams``, package data under ``fts_gym/data/hyperparams``)
is keyed by learner (``ppo``, ``sac``, ``ppo_lagrangian``); each entry holds rl-zoo3's keys and is
interpreted as rl-zoo3's ``ExperimentManager`` does (an entry is what rl-zoo3's
``<algo>.yml`` holds for the env id):

* ``n_envs`` (default 1) and ``n_timesteps`` (a number, ``!!float 3e5`` allowed) are
  removed; the rest goes to the algorithm's constructor;
* ``normalize``: ``true``/``false`` or a string such as
  ``"dict(norm_obs=True, norm_reward=True)"`` (or a YAML mapping) giving ``VecNormalize``
  keyword arguments, to which the algorithm's ``gamma`` is added;
* ``policy_kwargs``: a string such as ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``
  (or a YAML mapping with ``activation_fn: nn.Tanh``); ``activation_fn`` names a
  :mod:`torch.nn` activation (``Tanh``, ``nn.Tanh``, ``th.nn.Tanh``), ``net_arch`` is a
  list of layer widths or ``dict(pi=[...], vf=[...])`` (``qf`` for SAC).

Strings are parsed by :func:`parse_expression`, a whitelist (literals,
``dict(...)``, ``nn.<Activation>``), never evaluated: a hyperparameter file or a
run's ``config.json`` cannot run code.

* ``learning_rate`` / ``clip_range``: a number or ``"lin_<value>"`` (linear decay to 0).
* ``env_wrapper``: rl-zoo3's list of ``{import path: keyword arguments}`` (or a bare
  path), applied to each training env; only the wrappers in :data:`ENV_WRAPPERS` are
  accepted (a reward transform that leaves observations, actions and the task alone).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fts_gym.core.io import load_yaml_bounded
from fts_gym.core.validation import quote
from fts_gym.envs.registry import get_task
from fts_gym.training.algorithms import algorithm

#: rl-zoo3 keys that fts-gym train does not implement (wrappers and callbacks by import path).
UNSUPPORTED_KEYS = (
    "vec_env_wrapper",
    "frame_stack",
    "callback",
    "monitor_kwargs",
    "noise_type",
    "noise_std",
)
#: Keys whose string value is a schedule ``lin_<value>``.
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")


def hyperparams_path_for(env_id: str, path: str | os.PathLike[str] | None = None) -> Path:
    """The hyperparameter file of ``env_id``: its task record's (package data), or the one ``path`` names.

    ``path`` is a task's file (``<Name>-v<k>.yml``: one entry per learner) or a folder holding
    such files by the task's short name, like the package's ``fts_gym/data/hyperparams``.

    Raises
    ------
    ValueError
        The task has no hyperparameter file and no ``path`` is given.
    """
    record = get_task(env_id)
    if path is None:
        if record.hyperparams is None:
            raise ValueError(
                f"{record.id} has no hyperparameter file in its task record (pass --hyperparams PATH)"
            )
        return Path(record.hyperparams)
    p = Path(path)
    return p / f"{record.short_name}.yml" if p.is_dir() else p


def load_hyperparams_file(
    env_id: str, path: str | os.PathLike[str] | None = None
) -> dict[str, dict[str, Any]]:
    """Parse ``env_id``'s hyperparameter file (:func:`hyperparams_path_for`) and return ``{learner: raw entry}``.

    Raises
    ------
    ValueError
        The file is missing, is not YAML, passes a limit of
        :func:`fts_gym.core.io.load_yaml_bounded` (size, depth, aliases), or is not a
        mapping of mappings.
    """
    p = hyperparams_path_for(env_id, path)
    if not p.is_file():
        raise ValueError(f"hyperparameter file {str(p)!r} does not exist (pass --hyperparams PATH)")
    try:
        data = load_yaml_bounded(p, "hyperparameter file")
    except OSError as exc:
        raise ValueError(f"hyperparameter file {str(p)!r} cannot be read: {exc.strerror}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ValueError(
            f"hyperparameter file {str(p)!r} must map learner names to mappings of hyperparameters"
        )
    return data


def raw_hyperparams(
    env_id: str, path: str | os.PathLike[str] | None = None, algo: str = "ppo"
) -> dict[str, Any]:
    """The raw (unprocessed) entry of learner ``algo`` for ``env_id`` (:func:`load_hyperparams_file`); ``ValueError`` if none."""
    entry = algorithm(algo).name
    data = load_hyperparams_file(env_id, path)
    if entry not in data:
        raise ValueError(
            f"no {entry!r} hyperparameters for {env_id!r} in {str(hyperparams_path_for(env_id, path))!r}; "
            f"it has {sorted(data)}"
        )
    return copy.deepcopy(data[entry])


@dataclass
class Hyperparams:
    """One env's entry, interpreted the way rl-zoo3 does.

    Attributes
    ----------
    raw : dict
        The entry as written in the YAML file (saved with every run).
    n_envs : int
        Number of parallel envs in ``make_vec_env``.
    n_timesteps : int
        Default training budget (env steps summed over the envs).
    normalize : dict or None
        ``VecNormalize`` keyword arguments, or ``None`` for no normalization.
    algo_kwargs : dict
        Everything else, ready for the algorithm's constructor (``policy`` included).
    algo : str
        The algorithm (:data:`fts_gym.training.algorithms.ALGORITHMS`) the entry is for.
    env_wrappers : list of (str, dict)
        rl-zoo3's ``env_wrapper``: ``(import path, keyword arguments)`` pairs from
        :data:`ENV_WRAPPERS`, applied innermost first to every training env.
    """

    raw: dict[str, Any]
    n_envs: int
    n_timesteps: int
    normalize: dict[str, Any] | None
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    algo: str = "ppo"
    env_wrappers: list[tuple[str, dict[str, Any]]] = field(default_factory=list)

    @property
    def rollout_size(self) -> int:
        """Env steps per rollout: PPO ``n_steps * n_envs`` (``n_steps`` 2048 if unset), SAC ``train_freq * n_envs``."""

        return algorithm(self.algo).rollout_size(self.raw, self.n_envs)


#: The ``torch.nn`` activation classes a ``policy_kwargs`` string may name as ``nn.<Name>``.
ACTIVATIONS = (
    "CELU",
    "ELU",
    "GELU",
    "Hardsigmoid",
    "Hardswish",
    "Hardtanh",
    "Identity",
    "LeakyReLU",
    "LogSigmoid",
    "Mish",
    "PReLU",
    "ReLU",
    "ReLU6",
    "RReLU",
    "SELU",
    "SiLU",
    "Sigmoid",
    "Softplus",
    "Softsign",
    "Tanh",
    "Tanhshrink",
)


def parse_expression(text: str, key: str) -> Any:
    """Parse rl-zoo3's ``dict(...)`` strings without running them.

    Accepted: Python literals (numbers, strings, ``True``/``False``/``None``,
    lists, tuples, ``{...}`` dicts), ``dict(name=value, ...)`` calls with such
    values, and ``nn.<Activation>`` for the classes in :data:`ACTIVATIONS`
    (mapped to :mod:`torch.nn`). Nothing is evaluated: the text is parsed
    with :func:`ast.parse` and only these node types are walked.

    Parameters
    ----------
    text : str
        The value as written, e.g. ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``.
    key : str
        The hyperparameter's name, quoted in errors.

    Raises
    ------
    ValueError
        Anything else (names, attribute chains, other calls, operators), naming
        ``key`` and quoting ``text``.
    """
    import ast

    try:
        tree = ast.parse(text.strip(), mode="eval")
    except RecursionError:
        raise ValueError(f"hyperparameter {key}={text[:80]!r}... is nested too deeply") from None
    except SyntaxError as exc:
        raise ValueError(f"hyperparameter {key}={text!r} is not valid syntax ({exc.msg})") from None
    try:
        return _literal(tree.body)
    except RecursionError:
        raise ValueError(f"hyperparameter {key}={text[:80]!r}... is nested too deeply") from None
    except _Refused as exc:
        raise ValueError(
            f"hyperparameter {key}={text!r} is not allowed: {exc} (only literals, dict(...) and "
            f"nn.<Activation> with an activation from fts_gym.training.hyperparams.ACTIVATIONS)"
        ) from None


class _Refused(Exception):
    """A node outside the whitelist of :func:`parse_expression`."""


def _literal(node: Any) -> Any:
    import ast

    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool, type(None))):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _literal(node.operand)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _Refused("a sign applies to numbers only")
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_literal(e) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        if any(k is None for k in node.keys):
            raise _Refused("** in a dict")
        return {_literal(k): _literal(v) for k, v in zip(node.keys, node.values)}
    if isinstance(node, ast.Call):
        return _dict_call(node)
    if isinstance(node, ast.Attribute):
        return _activation(node)
    raise _Refused(f"{type(node).__name__} nodes are not literals")


def _dict_call(node: Any) -> dict[str, Any]:
    import ast

    if not (isinstance(node.func, ast.Name) and node.func.id == "dict") or node.args:
        raise _Refused("the only call allowed is dict(name=value, ...)")
    if any(kw.arg is None for kw in node.keywords):
        raise _Refused("** in dict(...)")
    return {kw.arg: _literal(kw.value) for kw in node.keywords}


#: The module paths an activation may be written with: ``nn.Tanh``, ``th.nn.Tanh``, ``torch.nn.Tanh``.
ACTIVATION_MODULES = ("nn", "th.nn", "torch.nn")


def _activation(node: Any) -> Any:
    import ast

    text = ast.unparse(node)
    module, _, name = text.rpartition(".")
    if module not in ACTIVATION_MODULES or name not in ACTIVATIONS:
        raise _Refused(f"attribute {text!r} is not nn.<Activation>")
    from torch import nn

    return getattr(nn, name)


def activation_by_name(value: Any, where: str) -> Any:
    """The :mod:`torch.nn` activation class named by ``value``, as SB3 documents ``activation_fn``.

    Parameters
    ----------
    value : str or type
        ``"Tanh"``, ``"nn.Tanh"``, ``"th.nn.Tanh"`` or ``"torch.nn.Tanh"`` (any name of
        :data:`ACTIVATIONS`), or one of those classes itself.
    where : str
        Where the value comes from, for the message.

    Raises
    ------
    ValueError
        Any other value, quoted.
    """
    from torch import nn

    if isinstance(value, type) and value in tuple(getattr(nn, n) for n in ACTIVATIONS):
        return value
    if isinstance(value, str):
        module, _, name = value.strip().rpartition(".")
        if (module in ACTIVATION_MODULES or module == "") and name in ACTIVATIONS:
            return getattr(nn, name)
    raise ValueError(
        f"{where}: policy_kwargs activation_fn must name a torch.nn activation "
        f"({', '.join(ACTIVATIONS)}; as Tanh, nn.Tanh or th.nn.Tanh), got {_quoted(value)}"
    )


def _quoted(value: Any) -> str:

    return quote(value)


def _net_arch(value: Any, where: str) -> list[int] | dict[str, list[int]]:
    """SB3's ``net_arch``: a list of layer widths, or ``dict(pi=[...], vf=[...])`` / ``dict(pi=[...], qf=[...])``."""

    def widths(v: Any) -> list[int] | None:
        if isinstance(v, (list, tuple)) and all(
            isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= MAX_LAYER_WIDTH for w in v
        ):
            return [int(w) for w in v]
        return None

    plain = widths(value)
    if plain is not None and len(plain) <= MAX_LAYERS:
        return plain
    if isinstance(value, dict) and value and set(value) <= {"pi", "vf", "qf"}:
        parts = {k: widths(v) for k, v in value.items()}
        if all(p is not None and len(p) <= MAX_LAYERS for p in parts.values()):
            return {k: p for k, p in parts.items() if p is not None}
    raise ValueError(
        f"{where}: policy_kwargs net_arch must be a list of at most {MAX_LAYERS} layer widths "
        f"(integers 1 to {MAX_LAYER_WIDTH}) or a dict of such lists under pi, vf (PPO) or qf (SAC), "
        f"got {_quoted(value)}"
    )


#: Most hidden layers, and the widest layer, a ``net_arch`` may ask for.
MAX_LAYERS = 16
MAX_LAYER_WIDTH = 4096


def linear_schedule(initial_value: float) -> Callable[[float], float]:
    """rl-zoo3's ``lin_<value>``: ``progress_remaining * initial_value`` (1 at the start, 0 at the end)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial_value

    return schedule


#: ``VecNormalize`` keyword arguments a ``normalize`` entry may set.
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")


def interpret(raw: dict[str, Any], where: str = "hyperparameters", algo: str = "ppo") -> Hyperparams:
    """Turn a raw entry for ``algo`` into :class:`Hyperparams` (rl-zoo3's preprocessing).

    Raises
    ------
    ValueError
        An unsupported key, a malformed schedule, normalize or policy_kwargs value.
    """
    if not isinstance(raw, dict):
        raise ValueError(f"{where} must be a mapping, got {raw!r}")
    hp = copy.deepcopy(raw)
    bad = [k for k in UNSUPPORTED_KEYS if k in hp]
    if bad:
        raise ValueError(f"{where}: keys {bad} are rl-zoo3 features fts-gym train does not support")
    n_envs = hp.pop("n_envs", 1)
    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"{where}: n_envs must be an integer >= 1, got {n_envs!r}")
    n_timesteps = _n_timesteps(hp, where)
    normalize = _normalize_kwargs(hp, where)
    env_wrappers = _env_wrappers(hp.pop("env_wrapper", []), where)
    _check_shaping_discount(env_wrappers, hp.get("gamma", 0.99), where)
    if "policy_kwargs" in hp:
        hp["policy_kwargs"] = _policy_kwargs(hp["policy_kwargs"], where)
    for key in SCHEDULE_KEYS:
        if isinstance(hp.get(key), str):
            hp[key] = _schedule(hp[key], key, where)

    if algorithm(algo).on_policy:
        n_steps = hp.get("n_steps", 2048)
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(f"{where}: n_steps must be an integer >= 1, got {n_steps!r}")
    else:
        try:
            algorithm(algo).rollout_size(hp, n_envs)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        if isinstance(hp.get("train_freq"), list):
            hp["train_freq"] = tuple(hp["train_freq"])
    hp.setdefault("policy", "MlpPolicy")
    return Hyperparams(
        raw=copy.deepcopy(raw),
        n_envs=n_envs,
        n_timesteps=n_timesteps,
        normalize=normalize,
        algo_kwargs=hp,
        algo=algo,
        env_wrappers=env_wrappers,
    )


#: Wrappers an ``env_wrapper`` entry may name -> the keyword arguments each takes (numbers or None).
#: ``ClipReward`` bounds the training reward, ``PotentialShaping`` adds potential-based shaping on the
#: tracking error (its ``gamma`` must be the entry's); the evaluation env and its metrics are untouched.
ENV_WRAPPERS: dict[str, tuple[str, ...]] = {
    "gymnasium.wrappers.ClipReward": ("min_reward", "max_reward"),
    "fts_gym.wrappers.PotentialShaping": ("gamma", "error_weight", "penalty_weight", "max_error"),
}


def _env_wrappers(value: Any, where: str) -> list[tuple[str, dict[str, Any]]]:
    """rl-zoo3's ``env_wrapper`` (a path, ``{path: kwargs}``, or a list of these) checked against :data:`ENV_WRAPPERS`."""
    items = value if isinstance(value, list) else [value]
    wrappers: list[tuple[str, dict[str, Any]]] = []
    for item in items:
        name: Any = item if isinstance(item, str) else None
        kwargs: Any = {} if isinstance(item, str) else None
        if isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            kwargs = {} if kwargs is None else kwargs
        if name not in ENV_WRAPPERS or not isinstance(kwargs, dict):
            raise ValueError(
                f"{where}: env_wrapper must name wrappers from {sorted(ENV_WRAPPERS)} "
                f"(as a path or {{path: {{keyword: value}}}}), got {item!r}"
            )
        allowed = ENV_WRAPPERS[name]
        bad = {
            k: v
            for k, v in kwargs.items()
            if k not in allowed
            or not (
                v is None
                or (
                    isinstance(v, (int, float))
                    and not isinstance(v, bool)
                    and (math.isfinite(v) or (k == "max_error" and v == math.inf))
                )
            )
        }
        if bad:
            raise ValueError(
                f"{where}: {name} takes finite numbers for {', '.join(allowed)} (max_error may be .inf), "
                f"got {_quoted(bad)}"
            )
        wrappers.append((name, dict(kwargs)))
    return wrappers


def _check_shaping_discount(wrappers: list[tuple[str, dict[str, Any]]], gamma: Any, where: str) -> None:
    """Potential-based shaping keeps the optimal policies only for the learner's own discount."""
    for name, kwargs in wrappers:
        if name == "fts_gym.wrappers.PotentialShaping" and kwargs.get("gamma") != gamma:
            raise ValueError(
                f"{where}: PotentialShaping gamma {kwargs.get('gamma')!r} must equal the entry's gamma {gamma!r}"
            )


def apply_env_wrappers(env: Any, wrappers: list[tuple[str, dict[str, Any]]]) -> Any:
    """``env`` inside the ``env_wrappers`` of :class:`Hyperparams` (innermost first)."""
    import importlib

    for name, kwargs in wrappers:
        module, _, cls = name.rpartition(".")
        env = getattr(importlib.import_module(module), cls)(env, **kwargs)
    return env


def _n_timesteps(hp: dict[str, Any], where: str) -> int:
    if "n_timesteps" not in hp:
        raise ValueError(f"{where}: n_timesteps is required")
    text = hp.pop("n_timesteps")
    try:
        if isinstance(text, bool):
            raise TypeError
        value = float(text)
        n_timesteps = int(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{where}: n_timesteps must be a number, got {text!r}") from None
    if n_timesteps < 1:
        raise ValueError(f"{where}: n_timesteps must be >= 1, got {text!r}")
    return n_timesteps


def _normalize_kwargs(hp: dict[str, Any], where: str) -> dict[str, Any] | None:
    if "normalize" not in hp:
        return None
    text = hp.pop("normalize")
    value = parse_expression(text, "normalize") if isinstance(text, str) else text
    if value is False:
        return None
    if value is True:
        normalize: dict[str, Any] = {}
    elif isinstance(value, dict) and all(k in NORMALIZE_KEYS for k in value):
        normalize = dict(value)
    else:
        raise ValueError(
            f"{where}: normalize must be true, false or a dict of {', '.join(NORMALIZE_KEYS)}, got {text!r}"
        )
    if "gamma" in hp:
        normalize["gamma"] = hp["gamma"]
    return normalize


def _policy_kwargs(value: Any, where: str) -> dict[str, Any]:
    """``policy_kwargs`` as a ``dict(...)`` string or a YAML mapping (``activation_fn: nn.Tanh`` allowed)."""
    text = value
    if isinstance(value, str):
        value = parse_expression(value, "policy_kwargs")
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise ValueError(f"{where}: policy_kwargs must be a mapping or a dict(...) string, got {text!r}")
    value = dict(value)
    if "activation_fn" in value:
        value["activation_fn"] = activation_by_name(value["activation_fn"], where)
    if "net_arch" in value:
        value["net_arch"] = _net_arch(value["net_arch"], where)
    return value


def _schedule(text: str, key: str, where: str) -> Callable[[float], float]:
    kind, _, value = text.partition("_")
    try:
        start = float(value)
    except ValueError:
        start = None
    if kind != "lin" or start is None:
        raise ValueError(f"{where}: {key} must be a number or 'lin_<number>', got {text!r}")
    return linear_schedule(start)


def hyperparams_digest(raw: dict[str, Any]) -> str:
    """SHA-256 of a raw hyperparameter entry as sorted JSON (its first 8 hex digits key compare's models folder)."""
    return hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode()).hexdigest()
