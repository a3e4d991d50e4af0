"""Read ``train/hyperparams/ppo.yml`` (rl-zoo3 format) and turn one entry into PPO arguments.

The file is keyed by env id; each entry holds rl-zoo3's keys. Interpretation
follows rl-zoo3's ``ExperimentManager`` so the same file works with
``python -m rl_zoo3.train --gym-packages fts_gym --conf-file train/hyperparams/ppo.yml``:

* ``n_envs`` (default 1) and ``n_timesteps`` (a number, ``!!float 3e5`` allowed) are
  removed; the rest goes to the algorithm's constructor;
* ``normalize``: ``true``/``false`` or a string such as
  ``"dict(norm_obs=True, norm_reward=True)"`` evaluated to ``VecNormalize`` keyword
  arguments, to which the algorithm's ``gamma`` is added;
* ``policy_kwargs``: a string such as ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``
  evaluated with ``nn`` = :mod:`torch.nn`;
* ``learning_rate`` / ``clip_range``: a number or ``"lin_<value>"`` (linear decay to 0).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: rl-zoo3 keys that fts-gym train does not implement (wrappers and callbacks by import path).
UNSUPPORTED_KEYS = (
    "env_wrapper",
    "vec_env_wrapper",
    "frame_stack",
    "callback",
    "monitor_kwargs",
    "noise_type",
    "noise_std",
)
#: Keys whose string value is a schedule ``lin_<value>``.
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")


def default_hyperparams_path() -> Path:
    """``train/hyperparams/ppo.yml`` of the source checkout (the package is installed editable)."""
    return Path(__file__).resolve().parents[2] / "train" / "hyperparams" / "ppo.yml"


def load_hyperparams_file(path: str | os.PathLike[str] | None = None) -> dict[str, dict[str, Any]]:
    """Parse the YAML file and return ``{env_id: raw entry}``.

    Raises
    ------
    ValueError
        The file is missing, is not YAML, or is not a mapping of mappings.
    """
    import yaml

    p = Path(path) if path is not None else default_hyperparams_path()
    if not p.is_file():
        raise ValueError(f"hyperparameter file {str(p)!r} does not exist (pass --hyperparams PATH)")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"hyperparameter file {str(p)!r} is not valid YAML: {exc}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ValueError(f"hyperparameter file {str(p)!r} must map env ids to mappings of hyperparameters")
    return data


def raw_hyperparams(env_id: str, path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The raw (unprocessed) entry of ``env_id``; ``ValueError`` if the file has none."""
    data = load_hyperparams_file(path)
    if env_id not in data:
        raise ValueError(
            f"no hyperparameters for {env_id!r} in {str(path or default_hyperparams_path())!r}; it has {sorted(data)}"
        )
    return copy.deepcopy(data[env_id])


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
    """

    raw: dict[str, Any]
    n_envs: int
    n_timesteps: int
    normalize: dict[str, Any] | None
    algo_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def rollout_size(self) -> int:
        """Env steps per PPO rollout: ``n_steps * n_envs`` (2048 * n_envs if ``n_steps`` is unset)."""
        return int(self.raw.get("n_steps", 2048)) * self.n_envs


def _eval_expression(text: str, key: str) -> Any:
    from torch import nn

    try:
        return eval(
            text,
            {
                "__builtins__": {},
                "dict": dict,
                "list": list,
                "tuple": tuple,
                "nn": nn,
                "True": True,
                "False": False,
            },
        )
    except Exception as exc:
        raise ValueError(
            f"hyperparameter {key}={text!r} could not be evaluated ({type(exc).__name__}: {exc})"
        ) from None


def linear_schedule(initial_value: float) -> Callable[[float], float]:
    """rl-zoo3's ``lin_<value>``: ``progress_remaining * initial_value`` (1 at the start, 0 at the end)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial_value

    return schedule


def interpret(raw: dict[str, Any], where: str = "hyperparameters") -> Hyperparams:
    """Turn a raw entry into :class:`Hyperparams` (rl-zoo3's preprocessing).

    Raises
    ------
    ValueError
        An unsupported key, a malformed schedule, normalize or policy_kwargs value.
    """
    hp = copy.deepcopy(raw)
    bad = [k for k in UNSUPPORTED_KEYS if k in hp]
    if bad:
        raise ValueError(f"{where}: keys {bad} are rl-zoo3 features fts-gym train does not support")
    n_envs = hp.pop("n_envs", 1)
    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"{where}: n_envs must be an integer >= 1, got {n_envs!r}")
    if "n_timesteps" not in hp:
        raise ValueError(f"{where}: n_timesteps is required")
    try:
        n_timesteps = int(float(hp.pop("n_timesteps")))
    except (TypeError, ValueError):
        raise ValueError(f"{where}: n_timesteps must be a number, got {raw['n_timesteps']!r}") from None
    if n_timesteps < 1:
        raise ValueError(f"{where}: n_timesteps must be >= 1, got {raw['n_timesteps']!r}")
    normalize: dict[str, Any] | None = None
    if "normalize" in hp:
        value = hp.pop("normalize")
        if isinstance(value, str):
            value = _eval_expression(value, "normalize")
        if value is True:
            normalize = {}
        elif isinstance(value, dict):
            normalize = dict(value)
        elif value is not False:
            raise ValueError(
                f"{where}: normalize must be true, false or a dict(...) string, got {raw['normalize']!r}"
            )
        if normalize is not None and "gamma" in hp:
            normalize["gamma"] = hp["gamma"]
    if isinstance(hp.get("policy_kwargs"), str):
        hp["policy_kwargs"] = _eval_expression(hp["policy_kwargs"], "policy_kwargs")
    for key in SCHEDULE_KEYS:
        if isinstance(hp.get(key), str):
            kind, _, value = hp[key].partition("_")
            try:
                start = float(value)
            except ValueError:
                start = None
            if kind != "lin" or start is None:
                raise ValueError(f"{where}: {key} must be a number or 'lin_<number>', got {hp[key]!r}")
            hp[key] = linear_schedule(start)
    hp.setdefault("policy", "MlpPolicy")
    return Hyperparams(
        raw=copy.deepcopy(raw), n_envs=n_envs, n_timesteps=n_timesteps, normalize=normalize, algo_kwargs=hp
    )
