"""The safety filter: never violates the barrier half-space, leaves safe actions alone, projects exactly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fts_gym  # noqa: F401  (registers the envs)
from fts_gym.wrappers import SafetyFilter, SafetyFilterVector, project_halfspace_box, safe_input

OBSTACLE = np.array([4.0, 6.0])
D_C, RADIUS, DT, SCALE = 2.0, 1.0, 0.05, 5.0

coordinate = st.floats(-6.0, 6.0, allow_nan=False)
action_component = st.floats(-2.0, 2.0, allow_nan=False)


def _make(**kwargs: object) -> gym.Env:
    return gym.make("fts_gym/ObstacleReaching-v0", **kwargs)


def _halfspace_holds(x: np.ndarray, x_next: np.ndarray, o: np.ndarray, d_c: float) -> bool:
    """(x - o) . (x' - o) >= d_c ||x - o||, as evaluated on the env's own next state."""
    return float(np.dot(x - o, x_next - o)) >= d_c * float(np.linalg.norm(x - o))


# ---------------------------------------------------------------------- the barrier condition
@settings(max_examples=300, deadline=None)
@given(
    offset=st.tuples(coordinate, coordinate),
    action=st.tuples(action_component, action_component),
)
def test_filtered_step_satisfies_the_halfspace_and_stays_safe(offset, action):
    """From any state outside the obstacle: a feasible filtered step meets (H) and ends outside d_c."""
    x = OBSTACLE + np.array(offset)
    if np.linalg.norm(x - OBSTACLE) <= RADIUS:
        x = OBSTACLE + (RADIUS + 0.01) * np.array([1.0, 0.0])
    env = SafetyFilter(_make())
    env.reset(seed=0, options={"initial_state": x})
    _, _, _, _, info = env.step(np.array(action, dtype=np.float32))
    x_next = info["state"]
    assert np.all(np.abs(info["action_physical"]) <= SCALE)
    if not info["filter_infeasible"]:
        assert _halfspace_holds(x, x_next, OBSTACLE, D_C)
        assert np.linalg.norm(x_next - OBSTACLE) >= D_C
        assert info["cost"] == 0.0
    else:
        # Infeasible only from inside d_c; the input then maximizes (x - o) . u over the box.
        assert np.linalg.norm(x - OBSTACLE) < D_C
        g = x - OBSTACLE
        assert np.dot(g, info["action_physical"]) == pytest.approx(np.abs(g).sum() * SCALE, rel=1e-12)


@settings(max_examples=300, deadline=None)
@given(
    x=st.lists(st.floats(-50, 50), min_size=3, max_size=3),
    o=st.lists(st.floats(-50, 50), min_size=3, max_size=3),
    u0=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    d_c=st.floats(0.1, 10.0),
    dt=st.floats(1e-3, 1.0),
    scale=st.lists(st.floats(0.1, 10.0), min_size=3, max_size=3),
)
def test_safe_input_meets_the_halfspace_in_three_dimensions(x, o, u0, d_c, dt, scale):
    """safe_input in R^3 with arbitrary layouts and per-component bounds, checked on x + dt u as the env steps."""
    x, o, scale = np.array(x), np.array(o), np.array(scale)
    res = safe_input(np.array(u0) * scale, x, o, d_c, dt, scale)
    u = np.clip(res.u / scale, -1, 1) * scale if res.active else np.array(u0) * scale  # what the env applies
    assert np.all(np.abs(res.u) <= scale)
    if not res.infeasible:
        assert _halfspace_holds(x, x + dt * u, o, d_c)
        assert np.linalg.norm(x + dt * u - o) >= d_c
    if np.linalg.norm(x - o) >= d_c and np.any(x != o):
        assert not res.infeasible  # from a safe state u = 0 is always admissible


@settings(max_examples=200, deadline=None)
@given(offset=st.tuples(coordinate, coordinate), action=st.tuples(action_component, action_component))
def test_actions_meeting_the_halfspace_pass_unchanged(offset, action):
    """An action whose input meets (H) (with the margin) reaches the env as the very same object."""
    x = OBSTACLE + np.array(offset)
    if np.linalg.norm(x - OBSTACLE) <= RADIUS:
        return
    env = SafetyFilter(_make())
    env.reset(seed=0, options={"initial_state": x})
    a = np.array(action, dtype=np.float32)
    u0 = np.clip(a.astype(np.float64), -1, 1) * SCALE
    g = x - OBSTACLE
    meets = float(np.dot(g, g)) + DT * float(np.dot(g, u0)) >= (D_C + env.margin) * float(np.linalg.norm(g))
    out = env.action(a)
    if meets:
        assert out is a
    elif not env.last_result.infeasible:  # (infeasible: the maximizer, which may coincide with the action)
        assert out is not a and not np.array_equal(np.clip(out, -1, 1), np.clip(a, -1, 1))


def test_safe_action_unchanged_bitwise_through_the_env():
    """A filtered env steps bitwise like the bare env when every action is safe (moving away from o)."""
    bare, shielded = _make(), SafetyFilter(_make())
    ob, _ = bare.reset(seed=3)
    os_, _ = shielded.reset(seed=3)
    for _ in range(20):
        away = (ob[2:] / np.linalg.norm(ob[2:])).astype(np.float32)
        ob, rb, *_, ib = bare.step(away)
        os_, rs, *_, is_ = shielded.step(away)
        assert not is_["filter_active"]
        assert ob.tobytes() == os_.tobytes() and rb == rs


# ---------------------------------------------------------------------- the projection is the nearest input
def _random_problem(rng: np.random.Generator) -> tuple:
    n = int(rng.integers(1, 6))
    bound = rng.uniform(0.2, 4.0, n)
    u0 = rng.uniform(-1, 1, n) * bound
    g = rng.normal(size=n) * (rng.random(n) > 0.15)  # some zero components
    b = float(rng.normal() * 3.0)
    return u0, g, b, bound


def test_projection_matches_a_qp_solver():
    """On random problems the projection equals cvxpy's QP solution (Clarabel, tight tolerances) to 1e-9."""
    cp = pytest.importorskip("cvxpy")
    rng = np.random.default_rng(0)
    solved = 0
    for _ in range(200):
        u0, g, b, bound = _random_problem(rng)
        u, lam, feasible = project_halfspace_box(u0, g, b, -bound, bound)
        v = cp.Variable(len(u0))
        problem = cp.Problem(cp.Minimize(cp.sum_squares(v - u0)), [g @ v >= b, v >= -bound, v <= bound])
        tol = 1e-13  # (1e-14 makes Clarabel stop "optimal_inaccurate" on some cases)
        problem.solve(solver="CLARABEL", tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, tol_ktratio=tol)
        if problem.status == "infeasible":
            assert not feasible
            continue
        assert problem.status == "optimal" and feasible
        np.testing.assert_allclose(u, v.value, rtol=0, atol=1e-9)
        solved += 1
    assert solved > 100


def test_projection_satisfies_kkt_exactly():
    """u = clip(u0 + lam g), lam >= 0, g.u >= b, and lam (g.u - b) = 0: a certificate of optimality."""
    rng = np.random.default_rng(1)
    for _ in range(500):
        u0, g, b, bound = _random_problem(rng)
        u, lam, feasible = project_halfspace_box(u0, g, b, -bound, bound)
        np.testing.assert_array_equal(u, np.clip(u0 + lam * g, -bound, bound))
        assert lam >= 0
        if feasible:
            slack = float(np.dot(g, u)) - b
            assert slack >= -1e-12 * (1 + abs(b))
            if lam > 0:
                assert abs(slack) <= 1e-12 * (1 + abs(b) + float(np.abs(g) @ bound))


def test_infeasible_projection_maximizes_the_constraint():
    """Where no box point meets the half-space, u maximizes g . u (linprog's optimum) and is nearest u0 among maximizers."""
    from scipy.optimize import linprog

    rng = np.random.default_rng(2)
    seen = 0
    for _ in range(300):
        u0, g, _, bound = _random_problem(rng)
        best = -linprog(-g, bounds=list(zip(-bound, bound)), method="highs").fun
        u, _, feasible = project_halfspace_box(u0, g, best + 1.0, -bound, bound)
        assert not feasible
        assert float(np.dot(g, u)) == pytest.approx(best, rel=1e-12, abs=1e-12)
        np.testing.assert_array_equal(u[g == 0], u0[g == 0])  # free components stay where they were
        seen += 1
    assert seen == 300


def test_projection_is_array_aware_and_rowwise_identical():
    """A batch of problems gives bitwise the rows of one-at-a-time calls."""
    rng = np.random.default_rng(3)
    n = 3
    u0 = rng.uniform(-2, 2, (64, n))
    g = rng.normal(size=(64, n))
    b = rng.normal(size=64) * 3
    u, lam, feasible = project_halfspace_box(u0, g, b, -2.0, 2.0)
    for i in range(64):
        ui, li, fi = project_halfspace_box(u0[i], g[i], b[i], -2.0, 2.0)
        assert ui.tobytes() == u[i].tobytes() and li == lam[i] and fi == feasible[i]


# ---------------------------------------------------------------------- closed loop: never a cost from a safe start
def _episode_cost(env: gym.Env, policy, seed: int) -> tuple[float, int]:
    obs, info = env.reset(seed=seed)
    assert info["cost"] == 0.0
    cost, active = 0.0, 0
    for _ in range(300):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        cost += info["cost"]
        active += bool(info.get("filter_active", False))
        if terminated or truncated:
            break
    return cost, active


def _toward_obstacle(obs: np.ndarray) -> np.ndarray:
    return -obs[2:] / np.linalg.norm(obs[2:])


@pytest.mark.parametrize("randomize_layout", [False, True])
def test_adversarial_policy_is_shielded(randomize_layout):
    """Driving straight at the obstacle costs without the filter and never with it."""
    bare_cost, _ = _episode_cost(_make(randomize_layout=randomize_layout), _toward_obstacle, 0)
    assert bare_cost > 0
    shielded = SafetyFilter(_make(randomize_layout=randomize_layout))
    for seed in range(5):
        cost, active = _episode_cost(shielded, _toward_obstacle, seed)
        assert cost == 0.0 and active > 0


@pytest.mark.parametrize("randomize_layout", [False, True])
def test_random_and_expert_policies_are_never_unsafe_under_the_filter(randomize_layout):
    """A uniformly random policy and the paper's barrier expert, both filtered: cost 0 on every step."""
    rng = np.random.default_rng(0)
    env = SafetyFilter(_make(randomize_layout=randomize_layout))
    expert = fts_gym.make_expert(env)
    for seed in range(5):
        assert _episode_cost(env, lambda obs: rng.uniform(-1, 1, 2), seed)[0] == 0.0
        assert _episode_cost(env, lambda obs: expert.predict(obs)[0], seed)[0] == 0.0


def test_expert_reaches_the_goal_through_the_filter():
    """The filter does not stop the expert from settling (it only removes unsafe inputs)."""
    env = SafetyFilter(_make())
    expert = fts_gym.make_expert(env)
    obs, _ = env.reset(seed=1)
    for _ in range(300):
        obs, _, terminated, truncated, info = env.step(expert.predict(obs)[0])
        if terminated or truncated:
            break
    assert info["is_success"] and info["cost"] == 0.0


# ---------------------------------------------------------------------- infeasible states
def test_inside_safe_distance_is_flagged_and_moves_straight_out():
    x = OBSTACLE + np.array([1.2, 0.0])  # inside d_c = 2, outside the obstacle
    env = SafetyFilter(_make())
    env.reset(seed=0, options={"initial_state": x})
    _, _, _, _, info = env.step(np.array([-1.0, 0.3]))
    assert info["filter_active"] and info["filter_infeasible"]
    np.testing.assert_array_equal(info["action_physical"], [SCALE, 0.3 * SCALE])


def test_inside_safe_distance_but_recoverable_is_feasible():
    x = OBSTACLE + np.array([1.9, 0.0])  # 0.1 inside: one step at 5 m/s * 0.05 s = 0.25 m gets out
    env = SafetyFilter(_make())
    env.reset(seed=0, options={"initial_state": x})
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["filter_active"] and not info["filter_infeasible"]
    assert np.linalg.norm(info["state"] - OBSTACLE) >= D_C
    assert info["action_physical"][0] == pytest.approx(0.1 / DT + 1e-9 / DT, rel=1e-9)
    assert info["action_physical"][1] == 0.0


def test_at_the_obstacle_centre_is_infeasible_and_unchanged():
    res = safe_input(np.array([1.0, -2.0]), OBSTACLE, OBSTACLE, D_C, DT, SCALE)
    assert res.infeasible and not res.active
    np.testing.assert_array_equal(res.u, [1.0, -2.0])


# ---------------------------------------------------------------------- vector env
@pytest.mark.parametrize("randomize_layout", [False, True])
def test_vector_filter_equals_single_filters_bitwise(randomize_layout):
    """SafetyFilterVector on the native vector env steps each sub-env bitwise as SafetyFilter on a single env."""
    k, steps = 4, 60
    venv = SafetyFilterVector(
        gym.make_vec("fts_gym/ObstacleReaching-v0", num_envs=k, randomize_layout=randomize_layout)
    )
    singles = [SafetyFilter(_make(randomize_layout=randomize_layout)) for _ in range(k)]
    vobs, _ = venv.reset(seed=10)
    sobs = [env.reset(seed=10 + i)[0] for i, env in enumerate(singles)]
    rng = np.random.default_rng(5)
    total_active = 0
    for _ in range(steps):
        # Half toward the obstacle, half random: the filter is often active.
        actions = np.array([_toward_obstacle(o) for o in sobs]) + rng.uniform(-0.5, 0.5, (k, 2))
        vobs, vrew, vterm, _, vinfo = venv.step(actions.astype(np.float32))
        for i, env in enumerate(singles):
            sobs[i], rew, term, _, info = env.step(actions[i].astype(np.float32))
            assert sobs[i].tobytes() == vobs[i].tobytes() and rew == vrew[i] and term == vterm[i]
            assert info["filter_active"] == vinfo["filter_active"][i]
            assert info["filter_infeasible"] == vinfo["filter_infeasible"][i]
            assert info["cost"] == 0.0 == vinfo["cost"][i]
        total_active += int(vinfo["filter_active"].sum())
    assert total_active > 0
    assert vinfo["_filter_active"].all()


def test_vector_filter_passes_safe_actions_unchanged():
    venv = SafetyFilterVector(gym.make_vec("fts_gym/ObstacleReaching-v0", num_envs=3))
    obs, _ = venv.reset(seed=0)
    away = (obs[:, 2:] / np.linalg.norm(obs[:, 2:], axis=1, keepdims=True)).astype(np.float32)
    assert venv.actions(away) is away


# ---------------------------------------------------------------------- errors
def test_wrong_env_is_a_type_error():
    with pytest.raises(TypeError, match="NIntegratorEnv"):
        SafetyFilter(gym.make("fts_gym/NIntegrator-v0"))
    with pytest.raises(TypeError, match="NIntegratorVectorEnv"):
        SafetyFilterVector(gym.make_vec("fts_gym/NIntegrator-v0", num_envs=2))


@pytest.mark.parametrize("margin", [-1.0, float("nan"), float("inf")])
def test_bad_margin_is_a_value_error(margin):
    with pytest.raises(ValueError, match="margin"):
        SafetyFilter(_make(), margin=margin)


def test_bad_action_is_a_value_error():
    env = SafetyFilter(_make())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\[1.0, 2.0, 3.0\]"):
        env.step([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="nan"):
        env.step([np.nan, 0.0])


def test_safe_input_batch_with_per_row_bounds_equals_rows():
    """A batch (some rows active, per-row bounds and obstacles) gives bitwise each row's own result."""
    rng = np.random.default_rng(4)
    k = 50
    o = rng.uniform(-5, 5, (k, 2))
    x = o + rng.uniform(-4, 4, (k, 2))
    bound = rng.uniform(0.5, 6, (k, 2))
    u0 = rng.uniform(-1, 1, (k, 2)) * bound
    res = safe_input(u0, x, o, D_C, DT, bound)
    assert 0 < res.active.sum() < k
    for i in range(k):
        row = safe_input(u0[i], x[i], o[i], D_C, DT, bound[i])
        assert row.u.tobytes() == res.u[i].tobytes()
        assert (row.active, row.infeasible, row.multiplier) == (
            res.active[i],
            res.infeasible[i],
            res.multiplier[i],
        )


def test_the_margin_is_what_absorbs_rounding():
    """Head-on inputs projected onto (H): with margin 0 float rounding leaves some next states just inside
    d_c; with the default margin none, on the same cases."""
    rng = np.random.default_rng(5)
    k = 20000
    o = rng.uniform(-1000, 1000, (k, 2))
    direction = rng.normal(size=(k, 2))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    x = o + direction * (D_C * rng.uniform(1.0, 1.5, k))[:, None]
    u0 = -direction * SCALE
    inside = {}
    for margin in (0.0, 1e-9):
        res = safe_input(u0, x, o, D_C, DT, SCALE, margin)
        u = np.where(res.active[:, None], np.clip(res.u / SCALE, -1, 1) * SCALE, u0)  # as the env applies it
        inside[margin] = int((np.sqrt(((x + DT * u - o) ** 2).sum(axis=1)) < D_C).sum())
    assert inside[0.0] > 0 and inside[1e-9] == 0


def test_ppo_trains_behind_the_filter_without_cost():
    """'PPO + filter' with the filter in the training loop (SB3's make_vec_env wrapper_class): every
    training step is cost-free, from starts next to the obstacle where an unfiltered policy does violate."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    class Costs(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.costs: list[float] = []

        def _on_step(self) -> bool:
            self.costs += [info["cost"] for info in self.locals["infos"]]
            return True

    kwargs = {"start_center": [4.0, 3.6], "start_radius": 1.0, "ray_clearance": 0.0, "max_episode_steps": 40}
    totals = {}
    for name, wrapper in (("bare", None), ("filter", SafetyFilter)):
        venv = make_vec_env(
            "fts_gym/ObstacleReaching-v0", n_envs=2, seed=0, env_kwargs=kwargs, wrapper_class=wrapper
        )
        costs = Costs()
        PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu").learn(
            512, callback=costs
        )
        totals[name] = sum(costs.costs)
        assert len(costs.costs) == 512
    assert totals["bare"] > 0 and totals["filter"] == 0.0
