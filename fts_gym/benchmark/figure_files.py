"""matplotlib for the benchmark's figures: the headless back end, and saving a figure to a file.

matplotlib is the optional ``plot`` extra, imported when a figure is drawn.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the headless Agg back end; ``ImportError`` naming the extra if it is missing."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - the plot extra is part of the test extra
        raise ImportError('matplotlib is not installed, run `pip install "fts_gym[plot]"`') from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path) -> Path:
    """Write ``fig`` to ``path`` (120 dpi, tight), create its folder, close the figure."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    pyplot().close(fig)
    return path
