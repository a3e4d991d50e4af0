"""Geometric finite-time conditions for scalar systems and their settling-time function.

The paper's necessary and sufficient conditions on a scalar field ``h`` (``x' = h(x)``)
are in :mod:`fts_gym.analysis.conditions`, the settling time by Haimo's integral in
:mod:`fts_gym.analysis.settling_time`.
"""

from fts_gym.analysis.conditions import (
    NecessaryConditionResult,
    SufficientConditionResult,
    necessary_condition,
    sufficient_condition,
)
from fts_gym.analysis.settling_time import SettlingTimeResult, settling_time_function

__all__ = [
    "NecessaryConditionResult",
    "SufficientConditionResult",
    "SettlingTimeResult",
    "necessary_condition",
    "sufficient_condition",
    "settling_time_function",
]
