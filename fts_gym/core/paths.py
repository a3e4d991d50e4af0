"""Paths as they are recorded in committed results: relative to the checkout, never a machine's.

A results file (a study's CSV, JSON and Markdown, the command line it quotes) is read on other
machines, so the paths it records are relative: to the working directory (the checkout the
command runs in), to the folder that holds the installed package, or, for an absolute path
outside both, cut to the part that starts at a top-level folder of the checkout
(:data:`CHECKOUT_FOLDERS`). Standard library only.
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath

#: The checkout's top-level folders that results refer to; an absolute path through one of them
#: is recorded from that folder on (``/any/where/train/models/x`` -> ``train/models/x``).
CHECKOUT_FOLDERS = ("train", "runs", "baselines", "fts_gym", "docs", "tests")


def cut_at_checkout_folder(path: str) -> str | None:
    """The part of the absolute POSIX ``path`` from its first :data:`CHECKOUT_FOLDERS` component on.

    ``None`` when no component is one of them.

    Examples
    --------
    >>> cut_at_checkout_folder("/srv/clone/train/models/seed_0")
    'train/models/seed_0'
    >>> cut_at_checkout_folder("/srv/elsewhere") is None
    True
    """
    parts = PurePosixPath(path).parts[1:]
    for i, part in enumerate(parts):
        if part in CHECKOUT_FOLDERS:
            return str(PurePosixPath(*parts[i:]))
    return None


def portable_path(path: str | os.PathLike[str], *, cwd: str | os.PathLike[str] | None = None) -> str:
    """``path`` as a results file records it: relative, with ``/`` separators.

    A relative path is kept (normalized). An absolute one is made relative to ``cwd`` (default:
    the working directory) or to the folder that holds the ``fts_gym`` package when it lies
    inside one of them, else cut by :func:`cut_at_checkout_folder`; a path outside all of them
    is kept as given.
    """
    p = Path(path)
    if not p.is_absolute():
        return p.as_posix() if str(p) != "." else "."
    resolved = p.resolve()
    package_parent = Path(__file__).resolve().parents[2]
    for root in (Path(cwd) if cwd is not None else Path.cwd(), package_parent):
        try:
            rel = resolved.relative_to(root.resolve())
        except ValueError:
            continue
        return rel.as_posix() if rel.parts else "."
    cut = cut_at_checkout_folder(p.as_posix())
    return cut if cut is not None else str(path)
