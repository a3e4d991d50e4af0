"""Task parameters: set once at construction, read-only afterwards (the envs' descriptors)."""

from __future__ import annotations

from typing import Any

import numpy as np


class TaskParameter:
    """A task parameter: set once by the constructor, read-only afterwards (arrays stored read-only).

    The physics is built from the parameters at construction (the layout, the matrix exponential,
    the tabulated reference), so rebinding one later would silently not apply: it raises
    ``AttributeError``. The value lives in ``_<name>``, which the hot path reads directly.
    """

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.slot = name, "_" + name

    def __get__(self, env: Any, owner: type | None = None) -> Any:
        if env is None:
            return self
        try:
            return getattr(env, self.slot)
        except AttributeError:
            raise AttributeError(
                f"{type(env).__name__!r} object has no attribute {self.name!r} (not set yet)"
            ) from None

    def __set__(self, env: Any, value: Any) -> None:
        if hasattr(env, self.slot):
            raise AttributeError(
                f"{type(env).__name__}.{self.name} is fixed at construction (the physics is built from it); "
                f"make a new env with {self.name}={value!r} instead"
            )
        object.__setattr__(env, self.slot, _frozen(value))

    @staticmethod
    def redraw(env: Any, name: str, value: Any) -> None:
        """Replace a parameter from inside the env (a per-episode randomized layout)."""
        object.__setattr__(env, "_" + name, _frozen(value))


class TaskParameterView:
    """A task parameter on the vector env: read from the single env, not settable."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, venv: Any, owner: type | None = None) -> Any:
        if venv is None:
            return self
        return venv._task_parameter(self.name)

    def __set__(self, venv: Any, value: Any) -> None:
        raise AttributeError(
            f"{type(venv).__name__}.{self.name} is fixed at construction (the physics is built from it); "
            f"make a new env with {self.name}={value!r} instead"
        )


def _frozen(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        value = value.copy()
        value.flags.writeable = False
    return value
