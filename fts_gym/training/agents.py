"""Policy specs of ``fts-gym evaluate``: one string names any agent, and :func:`load_policy` builds it.

A spec is one of

``expert``, ``expert_tuned``, ``exponential``, ``oracle``
    The built-in references (:data:`~fts_gym.benchmark.references.REFERENCE_POLICIES`): the
    paper's controller with its gains, with the tuned gains, the exponential baseline, and each
    episode's own minimum-time input sequence (built per episode by the scorer).
``PATH.zip``
    A stable-baselines3 model of any algorithm (:data:`ALGORITHM_CLASSES`: PPO, SAC, TD3, A2C,
    DDPG; sb3-contrib's TQC, TRPO, ARS, RecurrentPPO, CrossQ where installed). The algorithm
    is ``algo`` when given, else read from the zip's ``data`` JSON (the module of its policy
    class; a TD3 zip with ``policy_delay = 1`` and ``target_noise_clip = 0`` is DDPG).
``PATH.json``, ``pretrained:NAME``
    A weights-only policy (:class:`fts_gym.policies.PretrainedPolicy`, JSON + npz), by path or
    by the name of a committed one of the env (``pretrained:ppo_seed0``).
``PATH.onnx``
    An ONNX graph ``obs -> action`` run by onnxruntime (``pip install fts_gym[onnx]``): its
    first input and first output; batched when the input's first axis is dynamic.
``package.module:name``
    A callable ``obs -> action`` or an object with SB3's ``predict(obs, deterministic=True)``
    (imported with the current directory on ``sys.path``). A ``torch.nn.Module`` is called on
    float32 tensors under ``torch.no_grad()``. It is called on a whole batch of observations
    when it accepts one (:func:`accepts_batch`), else on one observation at a time.

``vecnormalize`` adds observation normalization with saved statistics: fts_gym's
``vecnormalize.npz`` or SB3's ``VecNormalize.save`` pickle (``vecnormalize.pkl``, as rl-zoo3
writes it), read by :func:`load_vecnormalize` without running any code it names.

What loading trusts
-------------------
An SB3 zip is loaded with nothing in it unpickled
(:func:`~fts_gym.training.safe_load.inference_custom_objects`): SB3 reads its weights with
``torch.load(weights_only=True)`` (tensors only), and every entry of its ``data`` JSON that SB3
would cloudpickle is replaced by a stand-in: the env's spaces (checked against the zip's plain
text), the algorithm's own policy class, ``policy_kwargs`` rebuilt from plain text (torch
activations and optimizers, SB3's feature extractors) and placeholders for what evaluation never
reads. So a zip runs no code of its own, but its plain JSON values become attributes of the
model, and a zip with a custom policy class or feature extractor is refused. A
``module:name`` spec, by contrast, is code: importing it runs it, with your privileges.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import pickle
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from fts_gym.benchmark.references import REFERENCE_POLICIES
from fts_gym.envs.registry import get_task
from fts_gym.evaluation.environments import make_env
from fts_gym.evaluation.policies import CallablePolicy
from fts_gym.evaluation.protocol import PROTOCOL_SEED
from fts_gym.policies import PretrainedPolicy, shipped_policies
from fts_gym.training.safe_load import inference_custom_objects, zip_data
from fts_gym.training.vecnorm import VecNormalizeStats

__all__ = [
    "ALGORITHM_CLASSES",
    "LoadedPolicy",
    "accepts_batch",
    "algo_of_zip",
    "check_policy_spec",
    "file_sha256",
    "load_policy",
    "load_vecnormalize",
    "policy_kind",
]

#: Algorithm name -> (module, class) of the model classes an SB3 zip is loaded with.
ALGORITHM_CLASSES: dict[str, tuple[str, str]] = {
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "a2c": ("stable_baselines3", "A2C"),
    "ddpg": ("stable_baselines3", "DDPG"),
    "tqc": ("sb3_contrib", "TQC"),
    "trpo": ("sb3_contrib", "TRPO"),
    "ars": ("sb3_contrib", "ARS"),
    "ppo_lstm": ("sb3_contrib", "RecurrentPPO"),
    "crossq": ("sb3_contrib", "CrossQ"),
    "ppo_lagrangian": ("fts_gym.training.lagrangian", "PPOLagrangian"),
}
#: Module of a policy class -> algorithm (``stable_baselines3.td3.policies`` -> ``td3``).
_POLICY_MODULE = re.compile(r"^(stable_baselines3|sb3_contrib)\.(\w+)\.policies$")
_MODULE_ALGOS = {"recurrent_ppo": "ppo_lstm", "ppo_recurrent": "ppo_lstm"}
_CALLABLE_SPEC = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


@dataclass
class LoadedPolicy:
    """A policy ready for :func:`fts_gym.evaluation.evaluate`, with what the card says about it.

    Attributes
    ----------
    predictor : PolicyPredictor or None
        What acts (``None`` for ``oracle``: one open-loop policy per episode, built by the scorer).
    description : dict
        ``kind``, ``spec``, ``name`` and, by kind, ``algo``, ``path``, ``sha256``,
        ``num_timesteps``, ``checkpoint``, ``vecnormalize``.
    batched : bool
        It acts on a batch of observations in one call (the batched rollout is used).
    safety_filter : bool
        Evaluate it behind :class:`~fts_gym.wrappers.SafetyFilter` (a policy trained there).
    """

    predictor: Any
    description: dict[str, Any] = field(default_factory=dict)
    batched: bool = False
    safety_filter: bool = False


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def policy_kind(spec: str) -> str:
    """``reference``, ``sb3``, ``pretrained``, ``onnx`` or ``callable``: what ``spec`` names.

    Raises
    ------
    ValueError
        ``spec`` is none of them (the message names it and the forms).
    """
    if spec in REFERENCE_POLICIES:
        return "reference"
    if spec.startswith("pretrained:"):
        return "pretrained"
    suffix = Path(spec).suffix.lower()
    if suffix in (".zip", ".json", ".onnx"):
        if not Path(spec).is_file():
            raise ValueError(f"--policy {spec!r}: no such file")
        return {".zip": "sb3", ".json": "pretrained", ".onnx": "onnx"}[suffix]
    if _CALLABLE_SPEC.match(spec):
        return "callable"
    raise ValueError(
        f"--policy {spec!r} is not an SB3 .zip, a weights-only .json, an .onnx file, "
        f"pretrained:NAME, package.module:name or one of {', '.join(REFERENCE_POLICIES)}"
    )


def check_policy_spec(spec: str, algo: str | None = None, vecnormalize: str | None = None) -> str:
    """:func:`policy_kind` of ``spec`` with ``algo`` and ``vecnormalize`` checked against it."""
    kind = policy_kind(spec)
    if algo is not None:
        if kind != "sb3":
            raise ValueError(f"--algo applies to an SB3 .zip, not to --policy {spec!r}")
        if algo not in ALGORITHM_CLASSES:
            raise ValueError(f"--algo {algo!r} is not one of {', '.join(ALGORITHM_CLASSES)}")
    if vecnormalize is not None:
        if kind not in ("sb3", "callable", "onnx"):
            raise ValueError(f"--vecnormalize applies to an SB3 zip, ONNX or a callable, not to {spec!r}")
        if not Path(vecnormalize).is_file():
            raise ValueError(f"--vecnormalize {vecnormalize!r}: no such file")
    return kind


def algo_of_zip(data: dict[str, Any], where: str) -> str:
    """The algorithm of an SB3 zip's ``data`` JSON, read from its policy class's module."""
    module = (
        data.get("policy_class", {}).get("__module__") if isinstance(data.get("policy_class"), dict) else None
    )
    found = _POLICY_MODULE.match(module or "")
    if found is None:
        raise ValueError(f"{where}: cannot tell its algorithm (policy module {module!r}); give --algo")
    algo = _MODULE_ALGOS.get(found.group(2), found.group(2))
    if algo == "td3" and data.get("policy_delay") == 1 and data.get("target_noise_clip") == 0.0:
        algo = "ddpg"  # DDPG is TD3 with one policy update per critic update and no target smoothing
    if algo not in ALGORITHM_CLASSES:
        raise ValueError(f"{where}: algorithm {algo!r} is not supported; give --algo")
    return algo


# ---------------------------------------------------------------------- VecNormalize
class _Record:
    """An inert stand-in for a class named in a VecNormalize pickle: it only stores its state."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args

    def __setstate__(self, state: Any) -> None:
        self.state = state


def _inert(*args: Any) -> _Record:
    return _Record(*args)


class _StatsUnpickler(pickle.Unpickler):
    """Resolves only NumPy's array and dtype constructors; SB3's and gymnasium's classes become :class:`_Record`."""

    ARRAYS = {
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
    }
    RECORDS = {
        ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"),
        ("stable_baselines3.common.running_mean_std", "RunningMeanStd"),
        ("gymnasium.spaces.box", "Box"),
    }

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in self.ARRAYS:
            return getattr(importlib.import_module(module), name)
        if (module, name) in self.RECORDS:
            return _Record
        if module == "numpy.random._pickle" or module.startswith("numpy.random."):
            return _inert  # an observation space's generator: not needed
        raise pickle.UnpicklingError(f"it names {module}.{name}, which is not loaded")


def load_vecnormalize(path: str | os.PathLike[str]) -> VecNormalizeStats:
    """Observation-normalization statistics from ``vecnormalize.npz`` or an SB3 ``VecNormalize`` pickle.

    The pickle is read by an unpickler that builds NumPy arrays and inert records only, so
    no code it names runs.

    Raises
    ------
    ValueError
        The file is neither (the message names it).
    """
    if str(path).endswith(".npz"):
        return VecNormalizeStats.load(path)
    try:
        with open(path, "rb") as fh:
            root = _StatsUnpickler(fh).load()
        state = root.state
        obs, ret = state["obs_rms"].state, state["ret_rms"].state
        # The pickle's fields as a live VecNormalize has them: one conversion, VecNormalizeStats'.
        live = SimpleNamespace(
            obs_rms=SimpleNamespace(mean=np.asarray(obs["mean"]), var=obs["var"], count=obs["count"]),
            ret_rms=SimpleNamespace(mean=ret["mean"], var=ret["var"], count=ret["count"]),
            **{
                key: state[key]
                for key in ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward")
            },
        )
        return VecNormalizeStats.from_vecnormalize(live)
    except (
        OSError,
        EOFError,
        pickle.UnpicklingError,
        AttributeError,
        KeyError,
        TypeError,
        ValueError,
    ) as exc:
        raise ValueError(f"--vecnormalize {str(path)!r} is not VecNormalize statistics ({exc})") from None


# ---------------------------------------------------------------------- adapters
class BatchCallable:
    """A callable ``obs -> action`` that takes a batch ``(k, n) -> (k, m)`` as well as one observation."""

    def __init__(self, fn: Any, name: str) -> None:
        self.fn = fn
        self.name = name

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Any, None]:
        """``(fn(observation), None)``."""
        return self.fn(np.asarray(observation, dtype=np.float64)), None

    def __repr__(self) -> str:
        return f"BatchCallable({self.name})"


class TorchModule:
    """A ``torch.nn.Module`` as a callable: float32 tensors in, NumPy out, under ``torch.no_grad()``."""

    def __init__(self, module: Any) -> None:
        self.module = module

    def __call__(self, observation: Any) -> np.ndarray:
        import torch

        with torch.no_grad():
            out = self.module(torch.as_tensor(np.asarray(observation), dtype=torch.float32))
        return np.asarray(out.detach().cpu().numpy(), dtype=np.float64)


class ObsNormalized:
    """A predictor fed observations normalized by frozen VecNormalize statistics."""

    def __init__(self, predictor: Any, stats: VecNormalizeStats) -> None:
        self.predictor = predictor
        self.stats = stats

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Any, Any]:
        """The wrapped ``predict`` on ``stats.normalize_obs(observation)``."""
        return self.predictor.predict(
            self.stats.normalize_obs(observation),
            state=state,
            episode_start=episode_start,
            deterministic=deterministic,
        )

    def __repr__(self) -> str:
        return f"ObsNormalized({self.predictor!r})"


class OnnxPolicy:
    """An ONNX graph ``obs -> action`` on onnxruntime's CPU provider (its first input and output)."""

    def __init__(self, path: str) -> None:
        import onnxruntime

        self.session = onnxruntime.InferenceSession(path, providers=["CPUExecutionProvider"])
        node = self.session.get_inputs()[0]
        self.input = node.name
        self.dtype = np.float64 if node.type == "tensor(double)" else np.float32
        self.batch_axis = len(node.shape) >= 2 and not isinstance(node.shape[0], int)
        self.path = path

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """The graph's first output for the observation(s)."""
        obs = np.asarray(observation, dtype=self.dtype)
        single = obs.ndim == 1
        feed = obs[None] if single and self.batch_axis else obs
        out = np.asarray(self.session.run(None, {self.input: feed})[0], dtype=np.float64)
        return (out[0] if single and self.batch_axis else out), None

    def __repr__(self) -> str:
        return f"OnnxPolicy({self.path!r})"


def _is_torch_module(obj: Any) -> bool:
    return any(
        c.__module__ == "torch.nn.modules.module" and c.__name__ == "Module" for c in type(obj).__mro__
    )


def accepts_batch(predictor: Any, observations: np.ndarray) -> bool:
    """Whether ``predictor.predict`` acts on a batch as on each of its rows alone (within 1e-6).

    ``observations`` is a batch ``(k, n)`` with ``k >= 2``; any exception or a result of
    another shape means no.
    """
    try:
        batch = np.asarray(predictor.predict(observations, deterministic=True)[0], dtype=np.float64)
        rows = [
            np.asarray(predictor.predict(o, deterministic=True)[0], dtype=np.float64) for o in observations
        ]
    except Exception:  # a policy that cannot take a batch raises anything
        return False
    single = np.array([r.reshape(-1) for r in rows])
    if batch.shape[0] != len(rows) or batch.size != single.size:
        return False
    return bool(np.allclose(batch.reshape(single.shape), single, rtol=1e-6, atol=1e-6))


def _probe_observations(env_id: str, env_kwargs: dict[str, Any] | None) -> np.ndarray:
    """The first observations of protocol episodes 0 and 1 (a batch to try a policy on)."""
    env = make_env(env_id, env_kwargs)
    try:
        return np.array([env.reset(seed=PROTOCOL_SEED + i)[0] for i in range(2)])
    finally:
        env.close()


def _import_object(spec: str) -> Any:
    module_name, _, attr = spec.partition(":")
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"--policy {spec!r}: cannot import {module_name!r} ({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"--policy {spec!r}: {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _set_torch_threads() -> None:
    """One intra-op thread: the same arithmetic in every worker, whatever ``--jobs`` is."""
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


# ---------------------------------------------------------------------- loading
def _load_sb3(path: str, env_id: str, env_kwargs: dict[str, Any] | None, algo: str | None) -> LoadedPolicy:
    where = f"--policy {path!r}"
    data = zip_data(path)
    algo = algo or algo_of_zip(data, where)
    module, class_name = ALGORITHM_CLASSES[algo]
    try:
        algo_class = getattr(importlib.import_module(module), class_name)
    except ImportError:
        raise ValueError(f"{where}: algorithm {algo!r} needs the package {module.split('.')[0]!r}") from None
    env = make_env(env_id, env_kwargs)
    try:
        spaces = env.observation_space, env.action_space
    finally:
        env.close()
    objects = inference_custom_objects(path, algo_class, *spaces)
    model = algo_class.load(path, custom_objects=objects, device="cpu")
    _set_torch_threads()
    description = {
        "kind": "sb3",
        "algo": algo,
        "path": os.path.abspath(path),
        "sha256": file_sha256(path),
        "num_timesteps": int(data.get("num_timesteps", 0) or 0),
        "checkpoint": f"the model file given ({os.path.basename(path)})",
    }
    return LoadedPolicy(model, description, batched=True)


def _load_pretrained(spec: str, env_id: str) -> LoadedPolicy:
    if spec.startswith("pretrained:"):
        name = spec.removeprefix("pretrained:")
        paths = {p.stem: p for p in shipped_policies(env_id)}
        if name not in paths:
            raise ValueError(
                f"--policy {spec!r}: {env_id} has no committed policy {name!r} (it has: {', '.join(sorted(paths)) or 'none'})"
            )
        path = str(paths[name])
    else:
        path = spec
    policy = PretrainedPolicy.load(path)
    if policy.env_id != env_id:
        raise ValueError(f"--policy {spec!r} is a policy for {policy.env_id}, not {env_id}")
    description = {
        "kind": "pretrained",
        "algo": policy.algo,
        "learner": policy.learner,
        "path": os.path.abspath(path),
        "sha256": file_sha256(path),
        "num_timesteps": policy.num_timesteps,
        "train_seed": policy.train_seed,
        "checkpoint": policy.spec.get("checkpoint", {}).get("selection", "recorded in the policy file"),
        "safety_filter": policy.safety_filter,
    }
    return LoadedPolicy(
        policy, description, batched=not policy.safety_filter, safety_filter=policy.safety_filter
    )


def _load_callable(spec: str, env_id: str, env_kwargs: dict[str, Any] | None) -> LoadedPolicy:
    obj = _import_object(spec)
    if _is_torch_module(obj):
        obj.eval()
        obj = TorchModule(obj)
        _set_torch_threads()
    if callable(getattr(obj, "predict", None)):
        predictor: Any = obj
        form = "predict"
    elif callable(obj):
        predictor, form = BatchCallable(obj, spec), "callable"
    else:
        raise ValueError(
            f"--policy {spec!r} is neither callable nor has a predict method (it is {type(obj).__name__})"
        )
    batched = accepts_batch(predictor, _probe_observations(env_id, env_kwargs))
    if not batched and form == "callable":
        predictor = CallablePolicy(obj, name=spec)
    return LoadedPolicy(
        predictor, {"kind": "callable", "form": form, "batched_calls": batched}, batched=batched
    )


def load_policy(
    spec: str,
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    algo: str | None = None,
    vecnormalize: str | None = None,
) -> LoadedPolicy:
    """Build the policy ``spec`` names (see the module docstring) for ``env_id``.

    Parameters
    ----------
    spec : str
        The policy spec.
    env_id : str
        A registered id.
    env_kwargs : dict, optional
        The env's constructor arguments (its spaces and first observations are those of this env).
    algo : str, optional
        The algorithm of an SB3 zip (:data:`ALGORITHM_CLASSES`); default read from the zip.
    vecnormalize : str, optional
        Observation statistics (:func:`load_vecnormalize`).

    Raises
    ------
    ValueError
        A bad spec, a missing file, a zip that does not fit the env or cannot be loaded safely.
    """
    kind = check_policy_spec(spec, algo, vecnormalize)
    env_id = get_task(env_id).id
    if kind == "reference":
        loaded = LoadedPolicy(None, {"kind": "reference"})  # built on the evaluation env by the scorer
    elif kind == "sb3":
        loaded = _load_sb3(spec, env_id, env_kwargs, algo)
    elif kind == "pretrained":
        loaded = _load_pretrained(spec, env_id)
    elif kind == "onnx":
        try:
            predictor = OnnxPolicy(spec)
        except ImportError:
            raise ValueError(
                f"--policy {spec!r}: ONNX needs onnxruntime (pip install 'fts_gym[onnx]')"
            ) from None
        loaded = LoadedPolicy(
            predictor,
            {"kind": "onnx", "path": os.path.abspath(spec), "sha256": file_sha256(spec)},
            batched=predictor.batch_axis,
        )
    else:
        loaded = _load_callable(spec, env_id, env_kwargs)
    loaded.description = {"spec": spec, "name": _label(spec), **loaded.description}
    if vecnormalize is not None:
        loaded.predictor = ObsNormalized(loaded.predictor, load_vecnormalize(vecnormalize))
        loaded.description["vecnormalize"] = {
            "path": os.path.abspath(vecnormalize),
            "sha256": file_sha256(vecnormalize),
        }
    return loaded


def _label(spec: str) -> str:
    """A short name: the reference's name, a file's stem, or the callable's ``module:name``."""
    if spec in REFERENCE_POLICIES or _CALLABLE_SPEC.match(spec):
        return spec
    if spec.startswith("pretrained:"):
        return spec.removeprefix("pretrained:")
    return Path(spec).stem
