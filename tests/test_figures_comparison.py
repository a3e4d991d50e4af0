"""The compare figures: learning curves of every learner kind (with checkpoint evaluations), time versus safety."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from fts_gym.benchmark.figures_comparison import (
    _curve_panels,
    _learner_colors,
    _tradeoff_panel,
    learning_curves_figure,
    steps_label,
    tradeoff_figure,
)
from fts_gym.evaluation.metrics import EpisodeResult
from fts_gym.training.compare_jobs import PolicyRun

OBSTACLE = "fts_gym/ObstacleReaching-v0"


def _ep(i: int, ttg: float, cost: float = 0.0, clearance: float = 0.5) -> EpisodeResult:
    nan = math.nan
    return EpisodeResult(
        i,
        i,
        ttg,
        math.isfinite(ttg),
        -1.0,
        cost,
        clearance,
        False,
        1.0,
        0.0,
        0.0,
        0.01,
        0.01,
        nan,
        10,
        0.5,
        [0.0],
    )


def _runs() -> list[PolicyRun]:
    curve = [
        {"num_timesteps": n, "ep_return_mean": -1e4 / n, "success_rate": n / 4e5} for n in (1e5, 2e5, 4e5)
    ]
    evals = [{"num_timesteps": n, "success_rate": min(1.0, n / 2e5)} for n in (1e5, 2e5, 4e5)]
    runs = [
        PolicyRun(OBSTACLE, "expert", "expert", [_ep(0, 2.0), _ep(1, 2.2)]),
        PolicyRun(OBSTACLE, "oracle", "reference", [_ep(0, 1.0), _ep(1, 1.1)]),
    ]
    for kind in ("ppo", "sac", "ppo_lagrangian"):
        for seed in (0, 1):
            run = PolicyRun(
                OBSTACLE,
                f"{kind}_seed{seed}",
                kind,
                [_ep(0, 3.0, cost=2.0, clearance=-0.1), _ep(1, 3.5)],
                seed,
                400000,
            )
            run.curve, run.eval_curve = list(curve), list(evals)
            runs.append(run)
    runs.append(PolicyRun(OBSTACLE, "ppo_seed2", "ppo", [_ep(0, math.nan), _ep(1, math.nan)], 2, 400000))
    return runs


def test_steps_labels_are_short() -> None:
    assert [steps_label(x) for x in (0, 500, 2.5e4, 1e5, 1.5e6, 2e6)] == [
        "0",
        "500",
        "25k",
        "100k",
        "1.5M",
        "2M",
    ]


def test_learning_curves_draw_every_learner_kind_and_the_checkpoint_evaluations() -> None:
    import matplotlib.pyplot as plt

    runs = _runs()
    fig, (top, bottom) = plt.subplots(2, 1)
    _curve_panels(top, bottom, OBSTACLE, runs, _learner_colors(runs))
    colors = {line.get_color() for line in top.get_lines() if line.get_label() != "expert"}
    assert len(colors) == 3  # ppo, sac, ppo_lagrangian each in its colour
    marked = [line for line in bottom.get_lines() if line.get_marker() == "o"]
    assert len(marked) == 6 and list(marked[0].get_ydata()) == [0.5, 1.0, 1.0]
    assert {t.get_text() for t in top.get_legend().get_texts()} == {"PPO", "SAC", "ppo_lagrangian", "expert"}
    fig.canvas.draw()
    labels = [t.get_text() for t in bottom.get_xticklabels() if t.get_text()]
    assert labels and all(len(s) <= 5 for s in labels) and any(s.endswith("k") for s in labels)
    plt.close(fig)


def test_learning_curves_are_skipped_without_training_curves(tmp_path: Path) -> None:
    runs = [r for r in _runs() if not r.curve]
    assert learning_curves_figure(runs, tmp_path / "c.png") is None and not (tmp_path / "c.png").exists()
    assert learning_curves_figure(_runs(), tmp_path / "c.png") == tmp_path / "c.png"


def test_tradeoff_has_one_point_per_policy_and_seed_and_names_those_that_never_settle(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    runs = _runs()
    fig, ax = plt.subplots()
    _tradeoff_panel(ax, OBSTACLE, runs, _learner_colors(runs))
    offsets = np.concatenate([c.get_offsets() for c in ax.collections])
    assert len(offsets) == len(runs) - 1  # every run but the one that never settles
    assert [0.2, 3.25] in offsets.tolist()  # median clearance of (-0.1, 0.5), median time of (3.0, 3.5)
    assert "never settle: PPO seed 2" in ax.get_title()
    plt.close(fig)
    assert tradeoff_figure(runs, tmp_path / "t.png").stat().st_size > 1000


def test_learning_curves_ring_an_earlier_evaluated_checkpoint_only() -> None:
    import matplotlib.pyplot as plt

    runs = _runs()
    learners = [r for r in runs if r.eval_curve]
    learners[0].evaluated_timesteps = 200000  # validation picked an earlier checkpoint
    learners[1].evaluated_timesteps = 400000  # the final one: no ring
    fig, (top, bottom) = plt.subplots(2, 1)
    _curve_panels(top, bottom, OBSTACLE, runs, _learner_colors(runs))
    rings = [line for line in bottom.get_lines() if line.get_markerfacecolor() == "none"]
    assert len(rings) == 1 and list(rings[0].get_xdata()) == [200000] and list(rings[0].get_ydata()) == [1.0]
    plt.close(fig)
