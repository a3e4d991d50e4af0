"""Print the README's results table from the committed comparison (train/results/comparison.json).

Usage (from the checkout)::

    python tools/readme_table.py [--results train/results/comparison.json]

One row per env; one column per reference policy (the paper's expert, the tuned expert, the
exponential baseline, the minimum-time oracle) and per learner. A cell is the success rate and the
median time to goal (over settled episodes) of the comparison's 100 episodes; a learner's cell is
the interquartile mean over its training seeds of each seed's success rate and of each seed's
median time to goal (the ``across_seeds`` summaries). ``-``: the env has no such policy (or no
episode settled). The README holds this script's output verbatim between its
``<!-- results table -->`` markers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

#: The reference policies, as the comparison names them, and their column headings.
REFERENCES = {
    "expert": "expert",
    "expert_tuned": "tuned expert",
    "exponential": "exponential",
    "oracle": "oracle",
}
#: Column headings of the learners the comparison trains; any other learner keeps its own name.
LEARNERS = {"ppo": "PPO", "sac": "SAC", "ppo+filter": "PPO + filter", "ppo_lagrangian": "PPO-Lagrangian"}
DEFAULT_RESULTS = Path(__file__).resolve().parents[1] / "train" / "results" / "comparison.json"


def cell(success: float | None, time_to_goal: float | None) -> str:
    """``100% / 9.85 s``; ``-`` for a policy the env does not have."""
    if success is None:
        return "-"
    seconds = "-" if time_to_goal is None or math.isnan(time_to_goal) else f"{time_to_goal:.3g} s"
    return f"{100 * success:.0f}% / {seconds}"


def env_order(env_ids: list[str]) -> list[str]:
    """The envs in the registry's order (the order of every other table), unknown ones last."""
    import fts_gym  # noqa: F401  (registers the tasks)
    from fts_gym.envs.registry import task_ids

    known = [e for e in task_ids() if e in env_ids]
    return known + sorted(e for e in env_ids if e not in known)


def table(comparison: dict[str, Any]) -> str:
    """The Markdown table of ``comparison`` (the parsed comparison.json)."""
    summaries = comparison["summaries"]
    envs = env_order(list(summaries))
    learners: list[str] = [k for k in LEARNERS if any(k in summaries[e]["across_seeds"] for e in envs)]
    learners += sorted({k for e in envs for k in summaries[e]["across_seeds"]} - set(learners))
    headings = ["env", *REFERENCES.values(), *(f"{LEARNERS.get(k, k)} (IQM)" for k in learners)]
    lines = ["| " + " | ".join(headings) + " |", "|" + "---|" * len(headings)]
    for env_id in envs:
        summary = summaries[env_id]
        cells = [env_id.split("/")[-1]]
        for name in REFERENCES:
            ref = summary.get(name)
            cells.append(
                "-" if ref is None else cell(ref["success_rate"], ref["metrics"]["time_to_goal"]["median"])
            )
        for name in learners:
            across = summary["across_seeds"].get(name)
            cells.append(
                "-"
                if across is None
                else cell(across["success"]["iqm"], across["time_to_goal_median"]["iqm"])
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help="a comparison.json")
    args = parser.parse_args(argv)
    print(table(json.loads(args.results.read_text(encoding="utf-8"))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
