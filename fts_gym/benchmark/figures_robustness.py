"""The robustness figure of ``fts-gym robustness``: each metric against the perturbation level, per kind.

One row of panels per perturbation kind, one column per metric (success rate,
median time to goal of the settled episodes, median residual error, and the
violation rate where the env has a safety constraint); one line per policy with
its interval shaded; the residual-error panel also shows the neighbourhood the
paper's analysis predicts (:func:`~fts_gym.experiments.robustness.predicted_neighbourhood`,
dashed) and the goal tolerance (dotted), and disturbance panels mark the input
bound ``action_scale`` (a matched disturbance beyond it cannot be cancelled).
matplotlib (the ``plot`` extra) is imported inside the function.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import atomic_write_bytes

_METRICS = (
    ("success_rate", "success_ci", "success rate"),
    ("time_to_goal", "time_to_goal_ci", "time to goal [s] (settled)"),
    ("residual_error", "residual_error_ci", "residual error (last 20 %)"),
    ("violation_rate", "violation_ci", "violation rate"),
)


def robustness_figure(record: Mapping[str, Any], path: str | Path) -> Path:
    """Draw the sweep ``record`` (the JSON of :func:`fts_gym.experiments.robustness_run.run_robustness`) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = record["rows"]
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    constrained = any(r["violation_rate"] > 0 for r in rows) or "Obstacle" in record["env_id"]
    metrics = _METRICS if constrained else _METRICS[:3]
    fig, axes = plt.subplots(
        len(kinds), len(metrics), figsize=(3.6 * len(metrics), 2.7 * len(kinds)), squeeze=False
    )
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, kind in enumerate(kinds):
        for j, metric in enumerate(metrics):
            _panel(axes[i][j], record, kind, metric, policies, colors)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{record['env_id']}: {record['n_episodes']} paired episodes per point", fontsize=10)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return atomic_write_bytes(path, buffer.getvalue())


def _panel(
    ax: Any,
    record: Mapping[str, Any],
    kind: str,
    metric: tuple[str, str, str],
    policies: list[str],
    colors: list[str],
) -> None:
    """One panel: ``metric`` against the level of ``kind``, a line per policy with its interval shaded."""
    key, ci_key, label = metric
    rows = record["rows"]
    for c, policy in enumerate(policies):
        points = sorted((r for r in rows if r["kind"] == kind and r["policy"] == policy), key=_level)
        if not points:
            continue
        x = np.array([_level(r) for r in points])
        color = colors[c % len(colors)]
        ax.plot(x, [_number(r[key]) for r in points], "o-", color=color, label=policy, markersize=3)
        lo = [_number(r[ci_key][0]) for r in points]
        hi = [_number(r[ci_key][1]) for r in points]
        ax.fill_between(x, lo, hi, color=color, alpha=0.2, linewidth=0)
    if key == "residual_error":
        for c, policy in enumerate(policies):
            _theory(ax, rows, kind, policy, colors[c % len(colors)])
        tolerance = float(record["goal_tolerance"])
        ax.axhline(tolerance, color="0.3", linewidth=0.8, linestyle=":")
        ax.set_yscale("symlog", linthresh=max(tolerance / 10, 1e-6))
        ax.set_ylim(bottom=0.0)
    if kind.startswith("matched"):
        for bound in sorted(set(record["action_scale"])):
            ax.axvline(bound, color="0.5", linewidth=0.8, linestyle="-.")
    ax.set_title(f"{kind}: {label}", fontsize=8)
    ax.set_xlabel("level", fontsize=8)
    ax.tick_params(labelsize=7)
    if key in ("success_rate", "violation_rate"):
        ax.set_ylim(-0.05, 1.05)


def _level(row: Mapping[str, Any]) -> float:
    return float(row["level"])


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def _theory(ax: Any, rows: Any, kind: str, policy: str, color: str) -> None:
    """The neighbourhood the theory predicts for ``policy`` (dashed, its colour), where there is one."""
    theory = sorted(
        (_level(r), _number(r["predicted_neighbourhood"]))
        for r in rows
        if r["kind"] == kind and r["policy"] == policy
    )
    points = [p for p in theory if math.isfinite(p[1])]
    if points:
        ax.plot(
            [p[0] for p in points],
            [p[1] for p in points],
            "--",
            color=color,
            linewidth=1.2,
            label=f"theory ({policy})",
        )
        ax.legend(fontsize=6)
