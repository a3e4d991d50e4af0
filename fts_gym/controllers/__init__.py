"""The paper's finite-time controllers as expert policies (SB3 ``PolicyPredictor`` protocol).

One class per theorem of Garg & Panagou:

* :class:`TrackingExpert` - Theorem ``PathUni`` (eqs. ``F-traj``, ``path-u``, ``path-w``), UnicycleTracking;
* :class:`BarrierExpert` - Theorem ``BF FTS`` (eqs. ``BF eq``, ``u consens``), ObstacleReaching;
* :class:`LinearSystemExpert` - Theorem ``FTS Lin Sys`` (eq. ``u-FTS``), LinearSystem;
* :class:`CanonicalFormExpert` - Theorem ``LT FTS`` (eqs. ``xid exp``, ``LTI FTC``), NIntegrator;
* :class:`ScalarTrackingExpert` - Lemma ``Sclr FT`` (eq. ``scrl u``), ScalarTracking;
* the exponential baselines beside them (:mod:`fts_gym.controllers.exponential`): the same
  laws with ``alpha = 1`` and the LQR of :mod:`fts_gym.controllers.lqr`
  (``make_expert(env, law="exponential")``).

:func:`fts_gym.make_expert` builds the one for an env from its task record, with the env's
parameters bound; :func:`exact_settling_time` (module :mod:`fts_gym.controllers.settling`) gives the
continuous-time time to reach zero error under the unclipped law, the quantity the
``settling_time_bound`` methods bound.

Dependencies: :mod:`fts_gym.systems` and :mod:`fts_gym.core`; an expert is given the
env's parameters, it never reads an env itself; nothing from evaluation or training.
"""

from fts_gym.controllers.barrier import (
    BarrierExpert,
    barrier_gradient,
    barrier_value,
    paper_settling_time_bound,
    saddle_point,
)
from fts_gym.controllers.base import Expert, GainError
from fts_gym.controllers.canonical import (
    CanonicalFormExpert,
    canonical_gain_lower_bound,
    canonical_lyapunov,
    corrected_gain_rule,
    paper_gain_rule,
    path_coupling_constant,
    series_sig_power,
)
from fts_gym.controllers.exponential import (
    ExponentialBarrierExpert,
    ExponentialScalarExpert,
    ExponentialTrackingExpert,
)
from fts_gym.controllers.lqr import LQRExpert
from fts_gym.controllers.lti import LinearSystemExpert, lqr_gain, lyapunov_matrix
from fts_gym.controllers.scalar import ScalarTrackingExpert
from fts_gym.controllers.settling import (
    barrier_settling_time,
    canonical_settling_time,
    exact_settling_time,
    lti_settling_time,
    tracking_settling_time,
)
from fts_gym.controllers.tracking import TrackingExpert, wrap_angle

__all__ = [
    "Expert",
    "GainError",
    "TrackingExpert",
    "BarrierExpert",
    "LinearSystemExpert",
    "CanonicalFormExpert",
    "ScalarTrackingExpert",
    "LQRExpert",
    "ExponentialTrackingExpert",
    "ExponentialBarrierExpert",
    "ExponentialScalarExpert",
    "lqr_gain",
    "lyapunov_matrix",
    "barrier_value",
    "barrier_gradient",
    "saddle_point",
    "series_sig_power",
    "canonical_lyapunov",
    "canonical_gain_lower_bound",
    "paper_gain_rule",
    "corrected_gain_rule",
    "path_coupling_constant",
    "wrap_angle",
    "paper_settling_time_bound",
    "exact_settling_time",
    "canonical_settling_time",
    "lti_settling_time",
    "tracking_settling_time",
    "barrier_settling_time",
]
