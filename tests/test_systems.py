"""The pure physics layer (fts_gym.systems): exact steps, back-end agreement, references.

Reference formulas here are written independently: the textbook arc formula of
the unicycle, ``expm(A dt)`` plus a quadrature of the input integral for linear
systems, quadrature of ``r_dot`` for the references.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.integrate import quad, quad_vec

import fts_gym.systems as systems
from fts_gym.systems import (
    ARRAY,
    REFERENCES,
    SCALAR,
    CallableReference,
    Circle,
    FigureEight,
    LinearZOH,
    Reference,
    Sinusoid,
    StraightLine,
    canonical_form,
    make_reference,
    norm,
    single_integrator_step,
    squared_norm,
    unicycle_step,
    zoh_discretize,
)

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
periods = st.floats(1e-3, 0.5)


def test_systems_layer_does_not_import_gymnasium() -> None:
    """The physics layer stays pure so that vector envs and other front ends can reuse it."""
    for path in Path(systems.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            assert not any(n.split(".")[0] in ("gymnasium", "gym") for n in names), (path.name, names)


# ---------------------------------------------------------------------- ops
@given(st.floats(-50.0, 50.0))
def test_sinc_on_both_back_ends(z: float) -> None:
    expected = 1.0 if z == 0.0 else math.sin(z) / z
    assert SCALAR.sinc(z) == expected
    assert ARRAY.sinc(np.array([z, 0.0])).tolist() == [expected, 1.0]


def test_norm_and_squared_norm() -> None:
    assert squared_norm([3.0, 4.0]) == 25.0
    assert squared_norm([1.0, 2.0, 2.0]) == 9.0
    assert norm([3.0, 4.0], SCALAR) == 5.0
    np.testing.assert_array_equal(norm([np.array([3.0, 0.0]), np.array([4.0, 2.0])], ARRAY), [5.0, 2.0])


# ---------------------------------------------------------------------- unicycle
def _arc(x: float, y: float, th: float, u: float, w: float, dt: float) -> tuple[float, float, float]:
    """Textbook closed form of the unicycle under constant (u, w), w != 0."""
    return (
        x + u / w * (math.sin(th + w * dt) - math.sin(th)),
        y - u / w * (math.cos(th + w * dt) - math.cos(th)),
        th + w * dt,
    )


def _uni(x, y, th, u, w, dt, ops=SCALAR):
    """The step from a heading given as an angle (its cosine and sine computed here)."""
    c, s = (math.cos(th), math.sin(th)) if ops is SCALAR else (np.cos(th), np.sin(th))
    return unicycle_step(x, y, th, c, s, u, w, dt, ops)


@given(finite, finite, st.floats(-20.0, 20.0), st.floats(-10.0, 10.0), st.floats(-100.0, 100.0), periods)
def test_unicycle_step_matches_the_arc_formula(x, y, th, u, w, dt) -> None:
    assume(abs(w * dt) > 1e-3)  # the textbook form cancels catastrophically as w -> 0
    got = _uni(x, y, th, u, w, dt)
    expected = _arc(x, y, th, u, w, dt)
    # The carried cosine and sine are those of the new heading.
    np.testing.assert_allclose(
        got[3:], [math.cos(got[2]), math.sin(got[2])], rtol=0, atol=1e-14 * (1 + abs(got[2]))
    )
    got = got[:3]
    # The closed form loses about eps * |u / w| to cancellation; the step itself does not.
    tol = 1e-14 * (1.0 + abs(x) + abs(y)) + 1e-13 * abs(u / w) * (1.0 + abs(th))
    np.testing.assert_allclose(got, expected, rtol=0, atol=tol + 1e-13)
    assert got[2] == th + w * dt


@given(finite, finite, st.floats(-20.0, 20.0), st.floats(-10.0, 10.0), periods)
def test_unicycle_step_without_turning_is_a_straight_line(x, y, th, u, dt) -> None:
    got = _uni(x, y, th, u, 0.0, dt)[:3]
    np.testing.assert_allclose(
        got, [x + u * dt * math.cos(th), y + u * dt * math.sin(th), th], rtol=0, atol=1e-14
    )
    assert got[2] == th


@given(finite, finite, st.floats(-20.0, 20.0), st.floats(-10.0, 10.0), st.floats(-1e-6, 1e-6), periods)
def test_unicycle_step_is_continuous_as_omega_vanishes(x, y, th, u, w, dt) -> None:
    """No cancellation at tiny omega: the step stays within O(u w dt^2) of the straight line."""
    got = _uni(x, y, th, u, w, dt)
    straight = _uni(x, y, th, u, 0.0, dt)
    assert math.dist(got[:2], straight[:2]) <= abs(u * w) * dt * dt + 1e-14 * (1 + abs(x) + abs(y))


@given(finite, finite, st.floats(-20.0, 20.0), st.floats(-10.0, 10.0), st.floats(-50.0, 50.0), periods)
def test_unicycle_steps_compose(x, y, th, u, w, dt) -> None:
    """An exact flow: two half steps with the same input equal one full step."""
    half = _uni(x, y, th, u, w, dt / 2)
    twice = unicycle_step(*half, u, w, dt / 2, SCALAR)
    once = _uni(x, y, th, u, w, dt)
    np.testing.assert_allclose(twice, once, rtol=0, atol=1e-12 * (1 + abs(x) + abs(y) + abs(th)))


@given(st.integers(0, 2**32 - 1))
def test_unicycle_back_ends_agree_bitwise(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x, y, th, u = rng.uniform(-10, 10, size=(4, 16))
    w = rng.uniform(-50, 50, size=16)
    w[:3] = 0.0  # include the straight-line branch of sinc
    c, s = np.cos(th), np.sin(th)
    batch = unicycle_step(x, y, th, c, s, u, w, 0.05, ARRAY)
    for i in range(16):
        single = unicycle_step(
            float(x[i]),
            float(y[i]),
            float(th[i]),
            float(c[i]),
            float(s[i]),
            float(u[i]),
            float(w[i]),
            0.05,
            SCALAR,
        )
        assert [float(c[i]) for c in batch] == single


# ---------------------------------------------------------------------- single integrator
@given(st.lists(finite, min_size=2, max_size=5), st.lists(finite, min_size=5, max_size=5), periods)
def test_single_integrator_step(x, v, dt) -> None:
    v = v[: len(x)]
    assert single_integrator_step(x, v, dt) == [xi + dt * vi for xi, vi in zip(x, v)]


# ---------------------------------------------------------------------- linear systems
def test_canonical_form_structure() -> None:
    A, B = canonical_form([-1.0, -2.0, -1.0, 0.5])
    np.testing.assert_array_equal(A, [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-1.0, -2.0, -1.0, 0.5]])
    np.testing.assert_array_equal(B, [[0.0], [0.0], [0.0], [1.0]])
    A1, B1 = canonical_form([3.0])
    np.testing.assert_array_equal(A1, [[3.0]])
    np.testing.assert_array_equal(B1, [[1.0]])


@st.composite
def linear_systems(draw):
    n = draw(st.integers(1, 4))
    m = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    dt = draw(st.floats(1e-3, 0.5))
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, n)), rng.normal(size=(n, m)), dt, rng


@given(linear_systems())
def test_zoh_matches_expm_and_the_input_integral(system) -> None:
    A, B, dt, _ = system
    Ad, Bd = zoh_discretize(A, B, dt)
    np.testing.assert_allclose(Ad, scipy.linalg.expm(A * dt), rtol=1e-12, atol=1e-13)
    integral, err = quad_vec(lambda s: scipy.linalg.expm(A * s) @ B, 0.0, dt, epsabs=1e-14, epsrel=1e-13)
    np.testing.assert_allclose(Bd, integral, rtol=1e-10, atol=1e-12)


@given(linear_systems())
def test_zoh_is_a_semigroup(system) -> None:
    """Two periods of dt equal one of 2 dt: Ad(2dt) = Ad^2, Bd(2dt) = Ad Bd + Bd."""
    A, B, dt, _ = system
    Ad, Bd = zoh_discretize(A, B, dt)
    Ad2, Bd2 = zoh_discretize(A, B, 2 * dt)
    np.testing.assert_allclose(Ad2, Ad @ Ad, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(Bd2, Ad @ Bd + Bd, rtol=1e-11, atol=1e-12)


@given(linear_systems())
def test_linear_zoh_step_and_back_ends(system) -> None:
    A, B, dt, rng = system
    n, m = B.shape
    zoh = LinearZOH(A, B, dt)
    xs, us = rng.normal(size=(n, 8)), rng.normal(size=(m, 8))
    batch = zoh.step(list(xs), list(us))
    np.testing.assert_allclose(np.array(batch), zoh.Ad @ xs + zoh.Bd @ us, rtol=1e-12, atol=1e-12)
    for i in range(8):
        single = zoh.step([float(v) for v in xs[:, i]], [float(v) for v in us[:, i]])
        assert all(type(v) is float for v in single)
        assert single == [float(c[i]) for c in batch]


def test_linear_zoh_with_sparse_matrices() -> None:
    """Zero entries (a chain of integrators) and a zero row still give the right map."""
    A, B = canonical_form([0.0, 0.0, 0.0, 0.0])
    zoh = LinearZOH(A, B, 0.1)
    x, u = [1.0, 2.0, 3.0, 4.0], [5.0]
    np.testing.assert_allclose(zoh.step(x, u), zoh.Ad @ x + zoh.Bd @ u, rtol=1e-15, atol=1e-15)
    zero = LinearZOH(np.zeros((2, 2)), np.zeros((2, 1)), 0.1)
    assert zero.step([1.0, 2.0], [3.0]) == [1.0, 2.0]


# ---------------------------------------------------------------------- references
BUILT_INS = [
    Sinusoid(),
    Circle(),
    Circle(radius=3.0, rate=-1.2, center=(1.0, -2.0)),
    FigureEight(),
    FigureEight(3.0, 0.8),
    StraightLine(),
    StraightLine((-2.0, 0.3), (1.0, 1.0)),
]


@pytest.mark.parametrize("ref", BUILT_INS, ids=repr)
def test_reference_derivatives_are_consistent(ref: Reference) -> None:
    """r(t1) - r(t0) = int r_dot and r_dot(t1) - r_dot(t0) = int r_ddot, by quadrature."""
    for t0, t1 in [(0.0, 0.37), (1.3, 4.1), (-2.0, 9.5)]:
        r0, v0, _ = ref(t0)
        r1, v1, _ = ref(t1)
        for k in range(2):
            dr = quad(lambda s: ref(s)[1][k], t0, t1, epsabs=1e-11, epsrel=1e-11, limit=200)[0]
            dv = quad(lambda s: ref(s)[2][k], t0, t1, epsabs=1e-11, epsrel=1e-11, limit=200)[0]
            assert r1[k] - r0[k] == pytest.approx(dr, abs=1e-9)
            assert v1[k] - v0[k] == pytest.approx(dv, abs=1e-9)


@pytest.mark.parametrize("ref", BUILT_INS, ids=repr)
def test_reference_speed_bound_is_the_supremum(ref: Reference) -> None:
    ts = np.linspace(0.0, 40.0, 20001)
    speeds = np.array([np.linalg.norm(ref(t)[1]) for t in ts])
    assert np.all(speeds <= ref.speed_bound * (1 + 1e-12))
    assert speeds.max() >= ref.speed_bound * (1 - 1e-6)


@pytest.mark.parametrize("ref", BUILT_INS, ids=repr)
def test_reference_back_ends_agree_bitwise(ref: Reference) -> None:
    ts = np.linspace(-3.0, 12.0, 31)
    batch = ref.components(ts, ARRAY)
    for i, t in enumerate(ts):
        single = ref.components(float(t), SCALAR)
        assert [float(np.broadcast_to(c, ts.shape)[i]) for c in batch] == [float(v) for v in single]


def test_built_in_shapes() -> None:
    t = 1.7
    np.testing.assert_array_equal(Sinusoid()(t)[0], [t, math.cos(t)])
    np.testing.assert_allclose(Circle(2.0, 0.5)(t)[0], [2 * math.cos(0.5 * t), 2 * math.sin(0.5 * t)])
    np.testing.assert_allclose(FigureEight(2.0, 0.5)(t)[0], [2 * math.sin(0.5 * t), math.sin(t)])
    np.testing.assert_allclose(StraightLine((1.0, 0.5))(t)[0], [t, 0.5 * t])
    assert np.linalg.norm(Circle(2.0, 0.5)(t)[0]) == pytest.approx(2.0)


def test_make_reference() -> None:
    assert set(REFERENCES) == {"sinusoid", "circle", "figure_eight", "line"}
    for name, cls in REFERENCES.items():
        assert type(make_reference(name)) is cls
    ref = Circle(1.0)
    assert make_reference(ref) is ref
    wrapped = make_reference(lambda t: ([t, 0.0], [1.0, 0.0], [0.0, 0.0]))
    assert isinstance(wrapped, CallableReference) and wrapped.speed_bound is None
    np.testing.assert_array_equal(wrapped(2.5)[0], [2.5, 0.0])
    with pytest.raises(ValueError, match="unknown reference 'spiral'.*circle"):
        make_reference("spiral")


def test_callable_reference_on_both_back_ends() -> None:
    ref = CallableReference(
        lambda t: ([math.sin(t), t], [math.cos(t), 1.0], [-math.sin(t), 0.0]), speed_bound=math.sqrt(2)
    )
    assert ref.speed_bound == math.sqrt(2)
    single = ref.components(0.4, SCALAR)
    assert all(type(v) is float for v in single)
    assert single == (math.sin(0.4), 0.4, math.cos(0.4), 1.0, -math.sin(0.4), 0.0)
    batch = ref.components(np.array([0.4, 1.0]), ARRAY)
    assert [float(c[0]) for c in batch] == list(single)


@pytest.mark.parametrize(
    "fn, match",
    [
        (lambda t: ([0.0, 0.0], [0.0, 0.0]), "must return"),
        (lambda t: ([0.0, 0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), r"shape \(2,\)"),
        (lambda t: ([math.inf, 0.0], [0.0, 0.0], [0.0, 0.0]), "non-finite"),
        (lambda t: 1.0 / 0.0, "failed at t=0"),
        (lambda t: 3.0, "failed at t=0"),
    ],
)
def test_callable_reference_is_checked(fn, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CallableReference(fn)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: Circle(radius=0.0), r"Circle: radius must be a finite number > 0, got 0\.0"),
        (lambda: Circle(rate=math.nan), "Circle: rate must be finite, got nan"),
        (
            lambda: Circle(center=(0.0,)),
            r"Circle: center must have shape \(2,\), got shape \(1,\): \(0\.0,\)",
        ),
        (lambda: Circle(center=("a", 1.0)), r"Circle: center must be an array of numbers, got \('a', 1\.0\)"),
        (lambda: FigureEight(size=-1.0), "FigureEight: size must be a finite number > 0, got -1.0"),
        (
            lambda: FigureEight(rate=True),
            "FigureEight: rate must be a number or an array of numbers, got True",
        ),
        (
            lambda: StraightLine(velocity=(1.0, math.inf)),
            r"StraightLine: velocity must be finite, got \(1\.0, inf\)",
        ),
        (
            lambda: StraightLine(origin=3.0),
            r"StraightLine: origin must have shape \(2,\), got shape \(\): 3\.0",
        ),
        (
            lambda: CallableReference(lambda t: ([0, 0], [0, 0], [0, 0]), speed_bound=-1.0),
            "speed_bound must be >= 0 or None, got -1.0",
        ),
    ],
)
def test_built_in_reference_arguments_are_checked(build, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build()


@pytest.mark.parametrize("m", [1, 2, 3])
def test_clip_scale_back_ends_agree(m: int) -> None:
    """Clipping to [-1, 1], its squared norm, scaling and the saturation flag: the same on floats (unrolled for
    m <= 2) and arrays."""
    rng = np.random.default_rng(m)
    block = rng.uniform(-1.5, 1.5, size=(m, 50))
    block[:, 0] = 0.5  # a row inside the box on every component: not saturated
    block[:, 1] = [-1.0] * m  # exactly on the bound: not saturated either
    scale = tuple(float(s) for s in rng.uniform(1.0, 5.0, size=m))
    effort_a, scaled_a, saturated_a = ARRAY.clip_scale(block, scale)
    assert not saturated_a[0] and not saturated_a[1]
    assert saturated_a.any()
    clipped = np.clip(block, -1.0, 1.0)
    assert np.array_equal(effort_a, squared_norm(list(clipped)))
    assert np.array_equal(scaled_a, clipped * np.array(scale)[:, None])
    for j in range(block.shape[1]):
        effort, scaled, saturated = SCALAR.clip_scale(block[:, j].tolist(), scale)
        assert effort == float(effort_a[j])
        assert scaled == [float(s[j]) for s in scaled_a]
        assert saturated == bool(saturated_a[j]) == bool(np.any(np.abs(block[:, j]) > 1.0))


# ---------------------------------------------------------------------- small-vector kernels
@given(
    st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=2),
    st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=2),
    st.floats(-1e3, 1e3),
)
def test_unrolled_planar_kernels_equal_the_general_form(a: list[float], b: list[float], s: float) -> None:
    """The n = 2 paths of _ops do the general form's operations in its order: the same bits."""
    from fts_gym.systems._ops import add_scaled, difference, dot, subtract_scaled

    assert difference(a, b) == [x - y for x, y in zip(a, b)]
    assert add_scaled(a, s, b) == [x + s * y for x, y in zip(a, b)]
    assert subtract_scaled(a, s, b) == [x - s * y for x, y in zip(a, b)]
    assert subtract_scaled(a + [0.0], s, b + [0.0])[:2] == subtract_scaled(a, s, b)
    total = a[0] * b[0]
    total = total + a[1] * b[1]
    assert dot(a, b) == total
    three = a + [0.0]
    assert difference(three, b + [0.0])[:2] == difference(a, b)
    assert add_scaled(three, s, b + [0.0])[:2] == add_scaled(a, s, b)
    assert dot(three, b + [0.0]) == dot(a, b)
    assert squared_norm(three) == squared_norm(a)
