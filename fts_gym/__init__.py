"""fts_gym: finite-time control benchmarks from Garg & Panagou as Gymnasium environments.

``import fts_gym`` registers the environments listed in :data:`ENV_IDS`.
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.registration import register, registry

from fts_gym._version import __version__

#: Registered ids and their episode lengths (steps at the default ``dt``).
_REGISTRATIONS: dict[str, tuple[str, int]] = {
    "fts_gym/UnicycleTracking-v0": ("UnicycleTrackingEnv", 200),
    "fts_gym/ObstacleReaching-v0": ("ObstacleReachingEnv", 300),
    "fts_gym/NIntegrator-v0": ("NIntegratorEnv", 300),
    "fts_gym/LinearSystem-v0": ("LinearSystemEnv", 100),
    "fts_gym/ScalarTracking-v0": ("ScalarTrackingEnv", 200),
}
ENV_IDS: tuple[str, ...] = tuple(_REGISTRATIONS)

for _env_id, (_cls, _steps) in _REGISTRATIONS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point=f"fts_gym.envs:{_cls}",
            vector_entry_point=f"fts_gym.envs.vector:{_cls.replace('Env', 'VectorEnv')}",
            max_episode_steps=_steps,
        )


def make_expert(env_or_id: Any, **gains: Any) -> Any:
    """Return the paper's controller for an env; see :func:`fts_gym.controllers.make_expert`."""
    from fts_gym.controllers import make_expert as _make_expert

    return _make_expert(env_or_id, **gains)


def __getattr__(name: str) -> Any:
    """Lazy submodules: ``fts_gym.sb3`` (imports stable-baselines3 and torch) loads on first access only."""
    if name == "sb3":
        import importlib

        return importlib.import_module("fts_gym.sb3")
    raise AttributeError(f"module 'fts_gym' has no attribute {name!r}")


__all__ = ["ENV_IDS", "__version__", "make_expert"]
