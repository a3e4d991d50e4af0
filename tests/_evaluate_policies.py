"""Policies of tests/test_evaluate.py, imported by ``fts-gym evaluate --policy _evaluate_policies:NAME``."""

from __future__ import annotations

import time

import numpy as np


def _damping(obs: np.ndarray, m: int) -> np.ndarray:
    """``-clip(obs[..., :m])``: pushes the first ``m`` observation entries towards 0 (one obs or a batch)."""
    return -np.clip(np.asarray(obs, dtype=np.float64)[..., :m], -1.0, 1.0)


def damping_1d(obs: np.ndarray) -> np.ndarray:
    """A one-input policy."""
    return _damping(obs, 1)


def damping_2d(obs: np.ndarray) -> np.ndarray:
    """A two-input policy."""
    return _damping(obs, 2)


def nan_near_goal(obs: np.ndarray) -> np.ndarray:
    """``damping_2d``, but NaN once the observation is small (some step of the first episode)."""
    action = damping_2d(obs)
    small = np.linalg.norm(np.asarray(obs, dtype=np.float64), axis=-1, keepdims=True) < 0.3
    return np.where(small, np.nan, action)


def wrong_shape(obs: np.ndarray) -> np.ndarray:
    """Three entries where LinearSystem takes two."""
    return np.zeros(3)


def raises(obs: np.ndarray) -> np.ndarray:
    """Always fails."""
    raise RuntimeError("broken policy")


def strings(obs: np.ndarray) -> list[str]:
    """Not numbers."""
    return ["left", "right"]


def slow(obs: np.ndarray) -> np.ndarray:
    """Takes 2 s per call."""
    time.sleep(2.0)
    return np.zeros(2)
