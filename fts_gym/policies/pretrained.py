"""Trained policies as plain data: a JSON description and an ``.npz`` of the deterministic actor's weights.

SB3's ``model.zip`` holds cloudpickled objects, and the project's rule is that
data never runs code. An exported policy (:func:`fts_gym.training.export.export_run`
writes it) is two files:

``<name>.json``
    ``format`` (:data:`FORMAT`), ``env_id``, ``algo``, ``learner`` (``"ppo"``,
    ``"sac"``, ``"ppo+filter"``, ...), ``safety_filter``, ``seed``,
    ``num_timesteps`` (the exported checkpoint's steps), ``trained_timesteps`` (the final
    model's steps; files exported before the checkpoint selection lack it: they hold the final model) and
    ``checkpoint`` (how it was picked, :func:`fts_gym.training.checkpoint_eval.select_checkpoint`),
    ``hyperparams`` (the raw rl-zoo3 entry) and
    ``hyperparams_sha256``, ``weights`` (the npz file name) and
    ``weights_sha256``, and

    * ``network``: ``{"layers": [{"weight": key, "bias": key, "activation": name or null}, ...]}``,
      the actor's affine layers in order (:data:`ACTIVATIONS` names the nonlinearities);
    * ``observation``: ``{"dim": n, "normalize": null or {"mean", "var", "epsilon", "clip"}}``,
      SB3 ``VecNormalize``'s frozen statistics, applied as
      ``clip((obs - mean) / sqrt(var + epsilon), -clip, clip)``;
    * ``action``: ``{"dim": m, "squash": null or "tanh", "low", "high"}``.

``<name>.npz``
    The arrays the layers name, read with ``np.load(allow_pickle=False)``.

:class:`PretrainedPolicy` evaluates the actor with a NumPy forward pass in
float64: the deterministic action of SB3's ``predict``. A Gaussian policy
(PPO, PPO-Lagrangian) outputs its mean, clipped to ``[low, high]``; SAC's
squashed Gaussian outputs ``tanh`` of its mean rescaled from ``[-1, 1]`` to
``[low, high]`` (SB3's ``unscale_action``). No torch import.

The policies shipped with the package live in ``fts_gym/data/policies/<EnvName>/``
(:func:`shipped_policies`, :func:`load_shipped`).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.text import short_name

#: Format tag of the JSON file.
FORMAT = "fts_gym.policy/1"


def _gelu(x: np.ndarray) -> np.ndarray:
    from scipy.special import erf

    return 0.5 * x * (1.0 + erf(x / math.sqrt(2.0)))


#: Nonlinearities by name (those of ``torch.nn`` with default parameters).
ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
    "leaky_relu": lambda x: np.where(x > 0, x, 0.01 * x),
    "silu": lambda x: x / (1.0 + np.exp(-x)),
    "gelu": _gelu,
}
#: Output squashing names (``None``: the mean is clipped to the bounds).
SQUASHES = (None, "tanh")


def _float_vector(value: Any, name: str, dim: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (dim,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {dim} finite numbers, got {value!r}")
    return arr


def _normalization(obs: Mapping[str, Any], dim: int) -> tuple[np.ndarray, np.ndarray, float] | None:
    norm = obs.get("normalize")
    if norm is None:
        return None
    mean = _float_vector(norm.get("mean"), "observation.normalize.mean", dim)
    var = _float_vector(norm.get("var"), "observation.normalize.var", dim)
    eps, clip = float(norm.get("epsilon", math.nan)), float(norm.get("clip", math.nan))
    if not (eps >= 0 and clip > 0) or np.any(var < 0):
        raise ValueError(
            f"observation.normalize needs var >= 0, epsilon >= 0 and clip > 0, got {dict(norm)!r}"
        )
    return mean, np.sqrt(var + eps), clip


class PretrainedPolicy:
    """A trained deterministic actor evaluated in NumPy (float64); SB3's ``PolicyPredictor`` protocol.

    Parameters
    ----------
    spec : mapping
        The JSON description (see the module docstring).
    weights : mapping of str to ndarray
        The arrays the layers name.
    name : str, optional
        Label in result tables (default ``<learner>_seed<seed>``).

    Raises
    ------
    ValueError
        The description or the weights are malformed (the message names the field).
    """

    def __init__(
        self, spec: Mapping[str, Any], weights: Mapping[str, np.ndarray], name: str | None = None
    ) -> None:
        if spec.get("format") != FORMAT:
            raise ValueError(f"format must be {FORMAT!r}, got {spec.get('format')!r}")
        self.spec = dict(spec)
        self.env_id: str = spec["env_id"]
        self.algo: str = spec["algo"]
        self.learner: str = spec.get("learner", self.algo)
        self.safety_filter = bool(spec.get("safety_filter", False))
        self.train_seed = int(spec["seed"])
        self.num_timesteps = int(spec["num_timesteps"])
        self.trained_timesteps = int(spec.get("trained_timesteps", self.num_timesteps))
        self.name = name or f"{self.learner}_seed{self.train_seed}"
        self.obs_dim = int(spec["observation"]["dim"])
        self._norm = _normalization(spec["observation"], self.obs_dim)
        action = spec["action"]
        self.action_dim = int(action["dim"])
        self.squash = action.get("squash")
        if self.squash not in SQUASHES:
            raise ValueError(f"action.squash must be one of {SQUASHES}, got {self.squash!r}")
        self.low = _float_vector(action.get("low"), "action.low", self.action_dim)
        self.high = _float_vector(action.get("high"), "action.high", self.action_dim)
        self.layers = self._layers(spec["network"]["layers"], weights)

    def _layers(
        self, layers: Any, weights: Mapping[str, np.ndarray]
    ) -> list[tuple[np.ndarray, np.ndarray, Callable[[np.ndarray], np.ndarray] | None]]:
        out = []
        width = self.obs_dim
        if not isinstance(layers, list) or not layers:
            raise ValueError(f"network.layers must be a non-empty list, got {layers!r}")
        for i, layer in enumerate(layers):
            try:
                w = np.asarray(weights[layer["weight"]], dtype=np.float64)
                b = np.asarray(weights[layer["bias"]], dtype=np.float64)
            except KeyError as exc:
                raise ValueError(
                    f"network.layers[{i}] names array {exc} that the weights do not hold"
                ) from None
            if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
                raise ValueError(
                    f"network.layers[{i}]: weight {w.shape} and bias {b.shape} do not fit input width {width}"
                )
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ValueError(f"network.layers[{i}] has non-finite weights")
            act = layer.get("activation")
            if act is not None and act not in ACTIVATIONS:
                raise ValueError(
                    f"network.layers[{i}].activation must be one of {sorted(ACTIVATIONS)} or null, got {act!r}"
                )
            out.append((w, b, None if act is None else ACTIVATIONS[act]))
            width = w.shape[0]
        if width != self.action_dim:
            raise ValueError(f"the network outputs {width} numbers, the action has dim {self.action_dim}")
        return out

    @classmethod
    def load(cls, path: str | os.PathLike[str], name: str | None = None) -> PretrainedPolicy:
        """Read ``<name>.json`` and the npz it names (same folder; SHA-256 checked, ``allow_pickle=False``).

        Raises
        ------
        ValueError
            A file is unreadable, malformed or its digest does not match.
        """
        json_path = Path(path)
        try:
            spec = json.loads(json_path.read_text(encoding="utf-8"))
            weights_path = json_path.parent / Path(spec["weights"]).name
            data = weights_path.read_bytes()
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"policy {str(json_path)!r} is unreadable ({exc!r})") from None
        if hashlib.sha256(data).hexdigest() != spec.get("weights_sha256"):
            raise ValueError(f"policy {str(json_path)!r}: {weights_path.name} does not match weights_sha256")
        with np.load(weights_path, allow_pickle=False) as arrays:
            weights = {k: arrays[k] for k in arrays.files}
        return cls(spec, weights, name)

    def actor_output(self, observation: Any) -> np.ndarray:
        """The actor's pre-squash output (the Gaussian mean) for raw observation(s), float64, shape ``(k, m)``."""
        x = np.asarray(observation, dtype=np.float64)
        if x.ndim not in (1, 2) or x.shape[-1] != self.obs_dim:
            raise ValueError(
                f"observation must have shape ({self.obs_dim},) or (k, {self.obs_dim}), got {x.shape}"
            )
        x = np.atleast_2d(x)
        if self._norm is not None:
            mean, scale, clip = self._norm
            x = np.clip((x - mean) / scale, -clip, clip)
        for w, b, act in self.layers:
            x = x @ w.T + b
            if act is not None:
                x = act(x)
        return x

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Deterministic action(s) for raw observation(s): ``(n,) -> (m,)``, ``(k, n) -> (k, m)``, float32.

        Raises
        ------
        ValueError
            ``deterministic=False`` (only the deterministic actor is exported) or a misshapen observation.
        """
        if not deterministic:
            raise ValueError(
                "PretrainedPolicy holds only the deterministic actor; deterministic=False is not available"
            )
        single = np.ndim(observation) == 1
        out = self.actor_output(observation)
        if self.squash == "tanh":  # SB3 unscale_action of tanh(mean)
            out = self.low + 0.5 * (np.tanh(out) + 1.0) * (self.high - self.low)
        else:
            out = np.clip(out, self.low, self.high)
        action = out.astype(np.float32)
        return (action[0] if single else action), None

    def __call__(self, observation: Any) -> np.ndarray:
        return self.predict(observation)[0]

    def __repr__(self) -> str:
        return f"PretrainedPolicy({self.env_id!r}, {self.name!r}, {self.num_timesteps} steps)"


def policies_dir() -> Path:
    """The folder of the policies shipped with the package (``fts_gym/data/policies``)."""
    return Path(str(resources.files("fts_gym"))) / "data" / "policies"


def shipped_policies(env_id: str | None = None, root: str | os.PathLike[str] | None = None) -> list[Path]:
    """JSON files of the shipped policies (of ``env_id`` if given), sorted; ``root`` overrides :func:`policies_dir`."""

    base = Path(root) if root is not None else policies_dir()
    pattern = f"{short_name(env_id)}/*.json" if env_id is not None else "*/*.json"
    return sorted(base.glob(pattern)) if base.is_dir() else []


def load_shipped(env_id: str, root: str | os.PathLike[str] | None = None) -> list[PretrainedPolicy]:
    """Every shipped policy of ``env_id``, ordered by learner then seed."""
    found = [PretrainedPolicy.load(p) for p in shipped_policies(env_id, root)]
    for p in found:
        if p.env_id != env_id:
            raise ValueError(f"policy {p.name!r} in the {env_id} folder is for {p.env_id!r}")
    return sorted(found, key=lambda p: (p.learner, p.train_seed))
