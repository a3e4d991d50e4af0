"""The project's tracked text files state facts, not how they came about, and name no machine's paths.

Every file ``git ls-files`` lists (binary files skipped) is read: none may hold wording about the
history of the work (a numbered session, issue or turn, or the current session) or an absolute path of a
machine (a home, root, scratch or temporary folder). Results files record paths relative to the
checkout (:func:`fts_gym.core.paths.portable_path`; ``tools/relativize_paths.py`` rewrites old ones).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fts_gym.core.paths import cut_at_checkout_folder, portable_path

ROOT = Path(__file__).resolve().parents[1]
#: Wording about how the project came about. Written so that this file does not match itself.
HISTORY_WORDING = re.compile(
    r"\b(?:session|issue|turn)s? [0-9]|\bthis[ ]session\b|\bbefore[ ]issue\b", re.IGNORECASE
)
#: The start of an absolute path of a machine.
MACHINE_PATH = re.compile(r"/(?:work|tmp|root|home)/")


def tracked_text_files() -> dict[str, str]:
    """``{path: text}`` of every tracked file that is text (no NUL byte, valid UTF-8)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    listed = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.decode("utf-8")
    texts = {}
    for name in filter(None, listed.split("\0")):
        path = ROOT / name
        if not path.is_file():  # deleted in the work tree, not yet committed
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:
            continue
        try:
            texts[name] = data.decode("utf-8")
        except UnicodeDecodeError:
            continue
    return texts


def matches(pattern: re.Pattern[str], texts: dict[str, str]) -> list[str]:
    """``path:line: match`` for every match of ``pattern``."""
    found = []
    for name, text in texts.items():
        for m in pattern.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            found.append(f"{name}:{line}: {m.group(0)!r}")
    return found


def test_the_checks_see_the_repository() -> None:
    texts = tracked_text_files()
    assert "README.md" in texts and "pyproject.toml" in texts
    assert not any(name.endswith((".png", ".npz", ".gif")) for name in texts)


def test_no_history_wording_in_tracked_files() -> None:
    assert matches(HISTORY_WORDING, tracked_text_files()) == []


def test_no_machine_paths_in_tracked_files() -> None:
    assert matches(MACHINE_PATH, tracked_text_files()) == []


def test_the_patterns_catch_what_they_are_for() -> None:
    def spaced(text: str) -> str:  # "~" stands for a space, so that this file holds no match itself
        return text.replace("~", " ")

    sample = {
        "a.md": spaced("As Issue~14 asked in session~7, turn~3, this~session; before~issue~11.9."),
        "b.py": "return 0  # tissue 3, sessions of training, returns 2",
    }
    assert [m.split(": ", 1)[1] for m in matches(HISTORY_WORDING, sample)] == [
        repr(spaced(s)) for s in ("Issue~1", "session~7", "turn~3", "this~session", "before~issue")
    ]
    assert len(matches(MACHINE_PATH, {"c.csv": "x,/" + "work/main/train,/" + "tmp/x,/srv/ok"})) == 2


def test_portable_path_is_relative_to_the_checkout(tmp_path: Path) -> None:
    assert portable_path("train/models/x") == "train/models/x"
    assert portable_path(tmp_path / "runs" / "a", cwd=tmp_path) == "runs/a"
    assert portable_path(tmp_path, cwd=tmp_path) == "."
    assert portable_path(ROOT / "fts_gym" / "data", cwd=tmp_path) == "fts_gym/data"  # the package's folder
    assert portable_path("/srv/other/clone/train/models/seed_0", cwd=tmp_path) == "train/models/seed_0"
    assert portable_path("/srv/nowhere", cwd=tmp_path) == "/srv/nowhere"  # nothing to be relative to
    assert cut_at_checkout_folder("/srv/nowhere") is None


def test_relativize_paths_tool(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import relativize_paths
    finally:
        sys.path.remove(str(ROOT / "tools"))
    text = 'a,/srv/m/train/models/s_0\n{"command": "x --scratch-models /srv/m/train/models"}\n`/srv/q`\n'
    new, left = relativize_paths.relativize(text)
    assert new == 'a,train/models/s_0\n{"command": "x --scratch-models train/models"}\n`/srv/q`\n'
    assert left == ["/srv/q"]
    assert relativize_paths.relativize("1/2 and a/b/c")[0] == "1/2 and a/b/c"  # no absolute path
    committed = [str(ROOT / f) for f in relativize_paths.DEFAULT_FILES]
    assert relativize_paths.main(["--check", *committed]) == 0


def test_readme_table_is_the_scripts_output() -> None:
    """README.md holds ``python tools/readme_table.py``'s output verbatim between its markers."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import readme_table
    finally:
        sys.path.remove(str(ROOT / "tools"))
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    marker = "<!-- results table -->"
    assert readme.count(marker) == 2
    committed = readme.split(marker)[1].strip("\n")
    results = json.loads((ROOT / "train" / "results" / "comparison.json").read_text(encoding="utf-8"))
    assert committed == readme_table.table(results)
    assert len(readme.splitlines()) <= 150
