"""fts_gym: finite-time control benchmarks from Garg & Panagou as Gymnasium environments.

``import fts_gym`` registers the built-in tasks (:data:`ENV_IDS`, :mod:`fts_gym.tasks`);
:func:`make_expert` builds the paper's controller for any registered task.
"""

from __future__ import annotations

from typing import Any

from fts_gym._version import __version__
from fts_gym.envs.registry import task_ids
from fts_gym.tasks import BUILTIN_TASKS
from fts_gym.tasks.experts import make_expert

#: The ids of the built-in tasks (a task registered at run time is in ``task_ids()``).
ENV_IDS: tuple[str, ...] = tuple(task.id for task in BUILTIN_TASKS)


def __getattr__(name: str) -> Any:
    """Lazy submodules: ``fts_gym.sb3`` (imports stable-baselines3 and torch) loads on first access only."""
    if name == "sb3":
        import importlib

        return importlib.import_module("fts_gym.sb3")
    raise AttributeError(f"module 'fts_gym' has no attribute {name!r}")


__all__ = ["ENV_IDS", "__version__", "make_expert", "task_ids"]
