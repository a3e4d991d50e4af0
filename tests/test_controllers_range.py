"""Every expert gives a finite action and a NaN-free physical input for every finite observation.

Hypothesis draws entries over the whole float64 range (zeros, subnormals, up to 1.8e308);
the scaled / wide-range paths that make this hold are checked against the float64 ones
where both are valid, and the canonical-form expert against sympy at 1e200.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fts_gym import make_expert
from fts_gym.controllers import BarrierExpert, CanonicalFormExpert, LinearSystemExpert, TrackingExpert

anything = st.one_of(
    st.just(0.0),
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(-1e-300, 1e-300, allow_nan=False),
    st.sampled_from([1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308, 1e-12, 5e-324]),
)

EXPERTS = {
    "tracking": [
        make_expert("fts_gym/UnicycleTracking-v0"),
        TrackingExpert(k=2.0, alpha=0.05, k_omega=5.0, action_scale=5.0),
    ],
    "barrier": [
        make_expert("fts_gym/ObstacleReaching-v0"),
        BarrierExpert(2.0, k1=10.0, alpha=0.5, epsilon=1e6, action_scale=5.0),
        BarrierExpert(2.0, k1=10.0, alpha=0.05, epsilon=1e6, action_scale=5.0),
    ],
    "lti": [
        make_expert("fts_gym/LinearSystem-v0"),
        LinearSystemExpert(
            [[0.0, 1.0], [2.0, -1.0]], [[1.0, 0.0], [0.5, 1.0]], alpha=0.01, action_scale=10.0
        ),
    ],
    "canonical": [make_expert("fts_gym/NIntegrator-v0")]
    + [
        CanonicalFormExpert(np.linspace(-1, 1, n), [5.0] + [0.0] * (n - 1), k=2.0, alpha=(n - 0.5) / n)
        for n in (1, 2, 6)
    ],
}


def _check(ex, obs: np.ndarray) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow/invalid warning escapes either
        phys = ex.physical_action(obs)
        act, _ = ex.predict(obs)
    assert not np.any(np.isnan(phys)), (obs, phys)
    assert np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1.0), (obs, act)


@settings(max_examples=150, deadline=None)
@given(data=st.data(), family=st.sampled_from(sorted(EXPERTS)))
def test_finite_action_and_no_nan_over_the_whole_float_range(data: st.DataObject, family: str) -> None:
    for ex in EXPERTS[family]:
        obs = data.draw(arrays(np.float64, ex.obs_dim, elements=anything))
        if family == "tracking":  # the heading entries are cos/sin of an angle
            theta = data.draw(st.floats(-10.0, 10.0))
            obs[2:4] = math.cos(theta), math.sin(theta)
        _check(ex, obs)


def test_issue_reproducers() -> None:
    canonical = make_expert("fts_gym/NIntegrator-v0")
    for p in (1e108, 1e200, 1e300, 1.7e308):
        assert canonical.predict(np.full(4, p))[0].tolist() == [-1.0]
        assert canonical.predict(np.full(4, -p))[0].tolist() == [1.0]
    tracker = make_expert("fts_gym/UnicycleTracking-v0")
    obs = np.array([0.0, 5.5e307, 0.935, -0.354, 5.8e307, 1.7e308, -8.2e307, -9.5e307])
    u, omega = tracker.physical_action(obs)
    # |F_p| = |r_g_dot - k r_e |r_e|^(alpha-1)| ~ |r_g_dot| (the field term is ~1e215), near the float maximum
    assert u == pytest.approx(math.hypot(5.8e307, 1.7e308), rel=1e-14) and np.isfinite(omega)
    obs[4:6] = 1.7e308  # now |F_p| exceeds the float range: u = inf, omega stays finite
    u, omega = tracker.physical_action(obs)
    assert u == np.inf and np.isfinite(omega)


def _scaled_tracking(ex: TrackingExpert, obs: np.ndarray, E: int) -> np.ndarray:
    from fts_gym.controllers.tracking import _LENGTHS

    part = obs.copy()
    part[:, _LENGTHS] = np.ldexp(part[:, _LENGTHS], -E)
    out = ex._action(part, np.full(len(obs), E))
    out[:, 0] = np.ldexp(out[:, 0], E)
    return out


def test_scaled_paths_agree_with_float64_where_both_hold() -> None:
    """The wide-range formulas are the same laws: at ordinary magnitudes they match the float64 path."""
    rng = np.random.default_rng(3)
    obs = rng.normal(0.0, 3.0, (400, 8))
    th = rng.uniform(-math.pi, math.pi, 400)
    obs[:, 2], obs[:, 3] = np.cos(th), np.sin(th)
    tracker = EXPERTS["tracking"][0]
    for E in (-40, 7, 60):
        np.testing.assert_allclose(
            _scaled_tracking(tracker, obs, E), tracker._action(obs), rtol=1e-11, atol=1e-12
        )
    for ex in EXPERTS["lti"]:
        x = obs[:, :2]
        np.testing.assert_allclose(ex._scaled_action(x), ex._physical_action(x), rtol=1e-12, atol=1e-13)
    for ex in EXPERTS["barrier"]:
        x = obs[:, 4:8] * 1e3
        np.testing.assert_allclose(ex._scaled_action(x), ex._action(x), rtol=1e-12, atol=1e-13)
    for ex in EXPERTS["canonical"]:
        x = obs[:, : ex.obs_dim]
        np.testing.assert_allclose(ex._wide_action(x), ex._physical_action(x)[:, 0], rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("n", [2, 4])
def test_canonical_wide_path_matches_sympy_at_1e200(n: int) -> None:
    """Where float64 gave NaN the wide-range evaluation gives the exact input (sympy has no exponent limit)."""
    from tests.test_controllers_canonical import symbolic_control

    rng = np.random.default_rng(40 + n)
    a, k, alpha = rng.normal(size=n), rng.uniform(0.5, 3.0, n), (n - 0.3) / n
    ex = CanonicalFormExpert(a, [1.0] + [0.0] * (n - 1), k=k, alpha=alpha)
    for _ in range(3):
        err = rng.normal(size=n) * 1e200
        with np.errstate(all="ignore"):
            u_fast = ex._physical_action(err[None, :].copy())  # the public path (with fallback)
        u_sym, _ = symbolic_control(err, a, 1.0, k, alpha)
        assert math.isfinite(u_sym)
        assert abs(float(u_fast[0, 0]) - u_sym) <= 1e-9 * abs(u_sym), (err, u_fast, u_sym)
