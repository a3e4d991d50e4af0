"""The task records of the benchmark's built-in tasks, and the one place that registers them.

One module per task (``unicycle_tracking``, ``obstacle_reaching``, ``n_integrator``,
``linear_system``, ``scalar_tracking``, ``multi_obstacle_reaching``) defines its :class:`~fts_gym.envs.registry.TaskRecord`
``TASK`` beside its env; importing this package registers them all, in this order, with
:func:`~fts_gym.envs.registry.register_task`. :mod:`fts_gym.tasks.experts` builds any task's
expert from its record, :mod:`fts_gym.tasks.tuned_gains` reads and writes the tuned gains.
"""

from fts_gym.envs.registry import register_task
from fts_gym.tasks import (
    linear_system,
    multi_obstacle_reaching,
    n_integrator,
    obstacle_reaching,
    scalar_tracking,
    unicycle_tracking,
)

#: The built-in tasks, in the order the benchmark's tables list them.
BUILTIN_TASKS = (
    unicycle_tracking.TASK,
    obstacle_reaching.TASK,
    n_integrator.TASK,
    linear_system.TASK,
    scalar_tracking.TASK,
    multi_obstacle_reaching.TASK,
    *n_integrator.LEVELS,
    linear_system.SATURATED_TASK,
    scalar_tracking.SATURATED_TASK,
)

for _task in BUILTIN_TASKS:
    register_task(_task, replace=True)

__all__ = ["BUILTIN_TASKS"]
