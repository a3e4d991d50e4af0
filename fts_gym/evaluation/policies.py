"""Policy adapters: anything with SB3's ``predict``, or a plain callable ``obs -> action``.

Any object with Stable-Baselines3's ``PolicyPredictor`` protocol
(``predict(observation, state=None, episode_start=None, deterministic=True) ->
(action, state)``) can be evaluated: an expert from :func:`fts_gym.make_expert`,
an SB3 model, or a plain callable ``obs -> action`` wrapped by
:class:`CallablePolicy` (:func:`as_predictor` does this automatically).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


class CallablePolicy:
    """Wrap a callable ``obs -> action`` as a ``PolicyPredictor``.

    Parameters
    ----------
    fn : callable
        Maps one observation (1-D float64 array) to one action (array-like of
        shape ``(m,)``) in the env's normalized action units.
    name : str, optional
        Label used in reports; defaults to the callable's ``__name__``.

    Examples
    --------
    >>> zero = CallablePolicy(lambda obs: np.zeros(2), name="zero")
    >>> zero.predict(np.ones(8))[0]
    array([0., 0.])
    """

    def __init__(self, fn: Callable[[np.ndarray], Any], name: str | None = None) -> None:
        if not callable(fn):
            raise TypeError(f"CallablePolicy needs a callable obs -> action, got {fn!r}")
        self.fn = fn
        self.name = name or getattr(fn, "__name__", type(fn).__name__)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Return ``(action, None)`` for one observation or a batch (leading axis)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim <= 1:
            return np.asarray(self.fn(obs), dtype=np.float64), None
        return np.stack([np.asarray(self.fn(o), dtype=np.float64) for o in obs]), None

    def __repr__(self) -> str:
        return f"CallablePolicy({self.name})"


def as_predictor(policy: Any) -> Any:
    """Return ``policy`` if it has a ``predict`` method, else wrap a callable in :class:`CallablePolicy`.

    Raises
    ------
    TypeError
        ``policy`` has no ``predict`` method and is not callable.
    """
    if callable(getattr(policy, "predict", None)):
        return policy
    if callable(policy):
        return CallablePolicy(policy)
    raise TypeError(
        f"policy must have a predict(obs, ...) method (PolicyPredictor) or be a callable obs -> action, got {policy!r}"
    )
