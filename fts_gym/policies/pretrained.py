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

from fts_gym.core.io import read_bounded_bytes
from fts_gym.core.text import short_name
from fts_gym.core.validation import is_real_array_like, quote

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


#: Largest policy JSON read.
MAX_SPEC_BYTES = 1 << 20
#: Largest weights file read (the shipped ones are under 100 kB).
MAX_WEIGHTS_BYTES = 64 << 20
#: Largest array (uncompressed) read from a weights file.
MAX_ARRAY_BYTES = 16 << 20
#: Suffixes of pickled files (PyTorch state dicts, pickles) that are never read as weights.
PICKLED_SUFFIXES = (".pth", ".pt", ".pkl", ".pickle", ".ckpt", ".bin", ".zip")


def _float_vector(value: Any, name: str, dim: int) -> np.ndarray:
    if not is_real_array_like(value):
        raise ValueError(f"{name} must be {dim} finite numbers, got {quote(value)}")
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (dim,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {dim} finite numbers, got {quote(value)}")
    return arr


def _field(mapping: Any, key: str, where: str, kind: type | tuple[type, ...], optional: bool = False) -> Any:
    """``mapping[key]`` if it is of ``kind`` (bools are not ints), else ``ValueError`` naming ``where.key``."""
    name = f"{where}.{key}" if where else key
    if not isinstance(mapping, Mapping):
        raise ValueError(f"{where or 'the policy description'} must be a JSON object, got {quote(mapping)}")
    if key not in mapping:
        if optional:
            return None
        raise ValueError(f"the policy description has no field {name!r}")
    value = mapping[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if (isinstance(value, bool) and bool not in kinds) or not isinstance(value, kinds):
        names = " or ".join(k.__name__ for k in kinds)
        raise ValueError(f"policy field {name!r} must be of type {names}, got {quote(value)}")
    return value


def _count(mapping: Any, key: str, where: str, minimum: int, optional: bool = False) -> int | None:
    value = _field(mapping, key, where, int, optional)
    if value is not None and value < minimum:
        raise ValueError(
            f"policy field {where + '.' if where else ''}{key} must be >= {minimum}, got {value!r}"
        )
    return value


def _normalization(obs: Mapping[str, Any], dim: int) -> tuple[np.ndarray, np.ndarray, float] | None:
    norm = obs.get("normalize")
    if norm is None:
        return None
    where = "observation.normalize"
    mean = _float_vector(_field(norm, "mean", where, list), f"{where}.mean", dim)
    var = _float_vector(_field(norm, "var", where, list), f"{where}.var", dim)
    eps = float(_field(norm, "epsilon", where, (int, float)))
    clip = float(_field(norm, "clip", where, (int, float)))
    if not (math.isfinite(eps) and eps >= 0 and math.isfinite(clip) and clip > 0) or np.any(var < 0):
        raise ValueError(f"{where} needs var >= 0, epsilon >= 0 and clip > 0, got {quote(dict(norm))}")
    scale = np.sqrt(var + eps)
    if not np.all(scale > 0.0):  # a zero scale divides by zero: NaN actions
        zero = int(np.flatnonzero(~(scale > 0.0))[0])
        raise ValueError(
            f"{where}: var + epsilon must be > 0 for every component, got var[{zero}] = {float(var[zero])!r} "
            f"with epsilon = {eps!r}"
        )
    return mean, scale, clip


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
        if not isinstance(spec, Mapping):
            raise ValueError(f"the policy description must be a JSON object, got {quote(spec)}")
        if spec.get("format") != FORMAT:
            raise ValueError(f"format must be {FORMAT!r}, got {quote(spec.get('format'))}")
        self.spec = dict(spec)
        self.env_id: str = _field(spec, "env_id", "", str)
        self.algo: str = _field(spec, "algo", "", str)
        self.learner: str = _field(spec, "learner", "", str, optional=True) or self.algo
        self.safety_filter = bool(_field(spec, "safety_filter", "", bool, optional=True))
        self.train_seed = int(_count(spec, "seed", "", 0) or 0)
        self.num_timesteps = int(_count(spec, "num_timesteps", "", 0) or 0)
        trained = _count(spec, "trained_timesteps", "", 0, optional=True)
        self.trained_timesteps = self.num_timesteps if trained is None else int(trained)
        self.name = name or f"{self.learner}_seed{self.train_seed}"
        observation = _field(spec, "observation", "", Mapping)
        self.obs_dim = int(_count(observation, "dim", "observation", 1) or 1)
        self._norm = _normalization(observation, self.obs_dim)
        action = _field(spec, "action", "", Mapping)
        self.action_dim = int(_count(action, "dim", "action", 1) or 1)
        self.squash = action.get("squash")
        if self.squash not in SQUASHES:
            raise ValueError(f"action.squash must be one of {SQUASHES}, got {quote(self.squash)}")
        self.low = _float_vector(action.get("low"), "action.low", self.action_dim)
        self.high = _float_vector(action.get("high"), "action.high", self.action_dim)
        if np.any(self.low > self.high):
            raise ValueError(
                f"action.low must be <= action.high in every component, got low {self.low.tolist()} "
                f"and high {self.high.tolist()}"
            )
        if not isinstance(weights, Mapping):
            raise ValueError(f"weights must map array names to arrays, got {quote(weights)}")
        network = _field(spec, "network", "", Mapping)
        self.layers = self._layers(_field(network, "layers", "network", list), weights)

    def _layers(
        self, layers: Any, weights: Mapping[str, np.ndarray]
    ) -> list[tuple[np.ndarray, np.ndarray, Callable[[np.ndarray], np.ndarray] | None]]:
        out = []
        width = self.obs_dim
        if not isinstance(layers, list) or not layers:
            raise ValueError(f"network.layers must be a non-empty list, got {layers!r}")
        for i, layer in enumerate(layers):
            where = f"network.layers[{i}]"
            w_key, b_key = _field(layer, "weight", where, str), _field(layer, "bias", where, str)
            for key in (w_key, b_key):
                if key not in weights:
                    raise ValueError(f"{where} names array {quote(key)} that the weights do not hold")
                if not is_real_array_like(weights[key]):
                    raise ValueError(f"{where}: array {quote(key)} must hold real numbers")
            w = np.asarray(weights[w_key], dtype=np.float64)
            b = np.asarray(weights[b_key], dtype=np.float64)
            if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
                raise ValueError(
                    f"network.layers[{i}]: weight {w.shape} and bias {b.shape} do not fit input width {width}"
                )
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ValueError(f"network.layers[{i}] has non-finite weights")
            act = layer.get("activation")
            if act is not None and (not isinstance(act, str) or act not in ACTIVATIONS):
                raise ValueError(
                    f"network.layers[{i}].activation must be one of {sorted(ACTIVATIONS)} or null, got {quote(act)}"
                )
            out.append((w, b, None if act is None else ACTIVATIONS[act]))
            width = w.shape[0]
        if width != self.action_dim:
            raise ValueError(f"the network outputs {width} numbers, the action has dim {self.action_dim}")
        return out

    @classmethod
    def load(cls, path: str | os.PathLike[str], name: str | None = None) -> PretrainedPolicy:
        """Read ``<name>.json`` and the npz it names (same folder; SHA-256 checked, ``allow_pickle=False``).

        Only the arrays the layers name are read from the npz, each at most
        :data:`MAX_ARRAY_BYTES` uncompressed; the JSON and the npz are at most
        :data:`MAX_SPEC_BYTES` and :data:`MAX_WEIGHTS_BYTES`. A weights file
        with a pickle's suffix (:data:`PICKLED_SUFFIXES`, such as a PyTorch
        ``.pth``) is refused by name, unread.

        Raises
        ------
        ValueError
            A file is unreadable, too large, malformed or its digest does not match.
        """
        json_path = Path(path)
        where = f"policy {str(json_path)!r}"
        try:
            spec = json.loads(read_bounded_bytes(json_path, MAX_SPEC_BYTES, "policy").decode("utf-8"))
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"{where} is unreadable ({quote(exc)})") from None
        except ValueError as exc:
            raise ValueError(f"{where} is not a policy JSON ({quote(str(exc))})") from None
        if not isinstance(spec, dict):
            raise ValueError(f"{where}: the policy description must be a JSON object, got {quote(spec)}")
        weights_name = Path(_checked(lambda: _field(spec, "weights", "", str), where)).name
        weights_path = json_path.parent / weights_name
        if weights_path.suffix.lower() in PICKLED_SUFFIXES:
            raise ValueError(
                f"{where}: weights {weights_name!r} is a pickled file ({weights_path.suffix}); "
                "only .npz arrays are read (fts-gym export writes them)"
            )
        try:
            data = read_bounded_bytes(weights_path, MAX_WEIGHTS_BYTES, "policy weights")
        except OSError as exc:
            raise ValueError(f"{where}: weights {weights_name!r} are unreadable ({exc.strerror})") from None
        if hashlib.sha256(data).hexdigest() != spec.get("weights_sha256"):
            raise ValueError(f"{where}: {weights_path.name} does not match weights_sha256")
        layers = _checked(
            lambda: _field(_field(spec, "network", "", Mapping), "layers", "network", list), where
        )
        wanted = {
            str(layer.get(key))
            for layer in layers
            if isinstance(layer, Mapping)
            for key in ("weight", "bias")
            if isinstance(layer.get(key), str)
        }
        weights = _checked(lambda: _read_npz(data, wanted, weights_name), where)
        return _checked(lambda: cls(spec, weights, name), where)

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


def _checked(step: Callable[[], Any], where: str) -> Any:
    """``step()``, with a ``ValueError`` it raises prefixed by ``where`` (the file)."""
    try:
        return step()
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _read_npz(data: bytes, wanted: set[str], label: str) -> dict[str, np.ndarray]:
    """The arrays ``wanted`` of an npz file's bytes, each read only after its size is checked.

    Members the policy does not name are never decompressed; each named member
    must be an ``.npy`` array of at most :data:`MAX_ARRAY_BYTES` (its declared
    uncompressed size, and the size its header gives), read with
    ``allow_pickle=False``.

    Raises
    ------
    ValueError
        The bytes are not a zip, a named array is missing, too large, or not a plain array.
    """
    import io
    import zipfile

    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile:
        raise ValueError(f"weights {label!r} are not an npz file") from None
    arrays: dict[str, np.ndarray] = {}
    with archive:
        members = {info.filename: info for info in archive.infolist()}
        for key in sorted(wanted):
            info = members.get(f"{key}.npy")
            if info is None:
                continue  # reported by the layer that names it
            if info.file_size > MAX_ARRAY_BYTES:
                raise ValueError(
                    f"weights {label!r}: array {quote(key)} is {info.file_size} bytes uncompressed "
                    f"(at most {MAX_ARRAY_BYTES} read)"
                )
            try:
                with archive.open(info) as fh:
                    raw = fh.read(MAX_ARRAY_BYTES + 1)
                if len(raw) > MAX_ARRAY_BYTES:
                    raise ValueError(f"array {quote(key)} is larger than {MAX_ARRAY_BYTES} bytes")
                arrays[key] = np.load(io.BytesIO(raw), allow_pickle=False)
            except (OSError, EOFError, zipfile.BadZipFile, ValueError) as exc:
                raise ValueError(
                    f"weights {label!r}: array {quote(key)} is not a plain array ({exc})"
                ) from None
    return arrays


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
