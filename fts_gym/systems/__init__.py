"""Pure, batch-aware dynamics and exact zero-order-hold steps (no gymnasium import).

Each function is written once against an arithmetic back end
(:data:`SCALAR` for Python floats, :data:`ARRAY` for NumPy batches), so the
single and vector environments share one implementation of the physics.

Dependencies: NumPy, SciPy and :mod:`fts_gym.core.validation` only (no gymnasium, nothing
above this package).
"""

from fts_gym.systems._ops import ARRAY, SCALAR, ArrayOps, ScalarOps, norm, squared_norm
from fts_gym.systems.integrator import single_integrator_step
from fts_gym.systems.linear import LinearZOH, canonical_form, zoh_discretize
from fts_gym.systems.references import (
    REFERENCES,
    CallableReference,
    Circle,
    FigureEight,
    Reference,
    Sinusoid,
    StraightLine,
    make_reference,
)
from fts_gym.systems.unicycle import unicycle_step

__all__ = [
    "ARRAY",
    "SCALAR",
    "ArrayOps",
    "ScalarOps",
    "norm",
    "squared_norm",
    "single_integrator_step",
    "LinearZOH",
    "canonical_form",
    "zoh_discretize",
    "unicycle_step",
    "Reference",
    "Sinusoid",
    "Circle",
    "FigureEight",
    "StraightLine",
    "CallableReference",
    "REFERENCES",
    "make_reference",
]
