"""The figures of fts_gym.benchmark.plots: unclipped versus clipped runs, exact settling times, and that they draw."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from fts_gym.benchmark import plots  # noqa: E402
from fts_gym.benchmark.figures_scene import SCENE_FIGURE  # noqa: E402


def test_unclipped_runs_never_saturate_and_clipped_obstacle_does() -> None:
    ep_u, _ = plots.unclipped_rollout(plots.OBSTACLE, plots.OBSTACLE_START)
    ep_c, _ = plots.expert_rollout(plots.OBSTACLE, plots.OBSTACLE_START)
    assert ep_u.saturation == 0.0
    assert ep_c.saturation > 0.5  # the 45-degree segments of the paper-figure path are clipping
    assert ep_c.time_to_goal > 1.5 * ep_u.time_to_goal


def test_near_disc_start_stays_safe_in_continuous_time() -> None:
    env = plots.make_expert_env(plots.OBSTACLE)[0].unwrapped
    runs = plots._obstacle_runs(env)
    near = runs[1]
    start_clearance = np.linalg.norm(np.asarray(plots.OBSTACLE_NEAR_START) - env.obstacle) - env.safe_distance
    assert 0.05 < start_clearance < 0.15
    assert near["flow_clearance"] == pytest.approx(start_clearance, abs=1e-6)  # closest approach: the start
    assert not near["ep"].collision and near["ep"].min_clearance > 0.0
    assert np.linalg.norm(near["x"][-1] - env.goal) < 2e-3


def test_paper_figures_include_the_scene(tmp_path: Path) -> None:
    paths = plots.make_figures(tmp_path, which="paper")
    names = {p.name for p in paths}
    assert names == {*plots.PAPER_FIGURES, SCENE_FIGURE}
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_settling_bound_figure_draws(tmp_path: Path) -> None:
    path = plots.settling_bound_figure(plots.NINTEGRATOR, tmp_path, n_episodes=3)
    assert (
        path is not None
        and path.name == "settling_vs_bound_NIntegrator-v0.png"
        and path.stat().st_size > 10_000
    )
    assert plots.settling_bound_figure(plots.OBSTACLE, tmp_path, n_episodes=2) is None  # no bound


def test_make_figures_rejects_unknown_group(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="'nope'"):
        plots.make_figures(tmp_path, which="nope")
