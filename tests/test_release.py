"""What a release ships: every package data file is matched by a ``package-data`` glob of pyproject.toml."""

from __future__ import annotations

import fnmatch
import subprocess
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]


def _matches(path: str, pattern: str) -> bool:
    """setuptools' glob: ``*`` and ``?`` stay within one folder level."""
    parts, pieces = path.split("/"), pattern.split("/")
    return len(parts) == len(pieces) and all(fnmatch.fnmatchcase(a, b) for a, b in zip(parts, pieces))


def test_matching_is_per_folder_level() -> None:
    assert _matches("data/brackets/X-v0.json", "data/brackets/*.json")
    assert not _matches("data/brackets/sub/X-v0.json", "data/brackets/*.json")
    assert not _matches("data/brackets/X-v0.npz", "data/brackets/*.json")


def test_every_tracked_data_file_is_package_data() -> None:
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"][
        "fts_gym"
    ]
    listed = subprocess.run(
        ["git", "ls-files", "fts_gym/data"], cwd=ROOT, capture_output=True, text=True, check=False
    )
    if listed.returncode != 0 or not listed.stdout.strip():
        pytest.skip("not a git checkout")
    files = [line.removeprefix("fts_gym/") for line in listed.stdout.splitlines()]
    assert any(f.startswith("data/brackets/") for f in files)
    missing = [f for f in files if not any(_matches(f, g) for g in globs)]
    assert missing == [], f"not in [tool.setuptools.package-data] of pyproject.toml: {missing}"
