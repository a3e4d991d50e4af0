"""The measuring core of ``fts-gym bench``: comparisons, the report, interleaved rounds."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from fts_gym._version import __version__
from fts_gym.core.text import format_number


@dataclass
class Comparison:
    """One candidate against one reference, from interleaved rounds."""

    group: str
    candidate: str
    reference: str
    size: int
    unit: str
    candidate_rate: float
    reference_rate: float
    ratio: float
    ratio_min: float
    ratio_max: float
    target: str
    rounds: int


@dataclass
class BenchReport:
    """All comparisons of one run, with the machine they ran on."""

    machine: dict[str, Any]
    comparisons: list[Comparison] = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(
            {"machine": self.machine, "comparisons": [asdict(c) for c in self.comparisons]}, indent=2
        )

    def table(self) -> str:
        """A Markdown table of the comparisons."""
        lines = [
            "| group | candidate | reference | N | candidate | reference | ratio (min-max) | target |",
            "|---|---|---|---:|---:|---:|---:|---|",
        ]
        for c in self.comparisons:
            lines.append(
                f"| {c.group} | {c.candidate} | {c.reference} | {c.size} | {format_number(c.candidate_rate, si=True)} {c.unit} | "
                f"{format_number(c.reference_rate, si=True)} {c.unit} | {c.ratio:.3g} ({c.ratio_min:.3g}-{c.ratio_max:.3g}) | {c.target} |"
            )
        return "\n".join(lines)


def machine_info() -> dict[str, Any]:
    """Python, NumPy and CPU facts for the report."""
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "fts_gym": __version__,
        "cpu_count": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "platform": platform.platform(),
    }


def interleave(
    candidate: Callable[[], float], reference: Callable[[], float], rounds: int, higher_is_better: bool
) -> tuple[float, float, float, float, float]:
    """Alternate ``reference()`` and ``candidate()`` (each returns a rate or a time) ``rounds`` times.

    Returns
    -------
    tuple
        Median candidate value, median reference value, and the median, min and
        max of the per-round ratios ``candidate / reference``.
    """
    cand, ref, ratios = [], [], []
    for _ in range(rounds):
        r = reference()
        c = candidate()
        cand.append(c)
        ref.append(r)
        ratios.append(c / r)
    return (
        statistics.median(cand),
        statistics.median(ref),
        statistics.median(ratios),
        min(ratios),
        max(ratios),
    )


def time_steps(step: Callable[[], Any], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    return time.perf_counter() - t0
