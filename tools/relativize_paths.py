"""Rewrite the absolute machine paths in committed results files to paths relative to the checkout.

Usage (from the checkout)::

    python tools/relativize_paths.py                 # the teachers study's CSV, JSON and Markdown
    python tools/relativize_paths.py FILE [FILE ...] # any other text files
    python tools/relativize_paths.py --check         # exit 1 if a file still needs rewriting

An absolute path (a ``/`` at the start of a word, a quote, a backtick or a bracket, followed by
path characters with at least one more ``/``) is cut to its part from the first top-level folder
of the checkout it goes through (``fts_gym.core.paths.cut_at_checkout_folder``:
``/any/machine/train/models/x`` -> ``train/models/x``), the rule the study's own writer applies
(``fts_gym.core.paths.portable_path``). Only those path strings change; every other byte of the
file stays as it is. An absolute path through no checkout folder is reported and left alone
(exit status 1).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from fts_gym.core.paths import cut_at_checkout_folder

#: The committed files whose writer recorded machine paths before it recorded relative ones.
DEFAULT_FILES = (
    "train/results/teachers/teachers.csv",
    "train/results/teachers/teachers.json",
    "train/results/teachers/teachers.md",
)
ABSOLUTE_PATH = re.compile(r"(?:(?<=^)|(?<=[\s\"'`(\[=,]))/[\w.+@-]+(?:/[\w.+@*-]+)+/?", re.MULTILINE)


def relativize(text: str) -> tuple[str, list[str]]:
    """``text`` with its absolute paths cut to the checkout, and the absolute paths it could not cut."""
    left: list[str] = []

    def cut(match: re.Match[str]) -> str:
        path = match.group(0)
        relative = cut_at_checkout_folder(path.rstrip("/"))
        if relative is None:
            left.append(path)
            return path
        return relative + ("/" if path.endswith("/") else "")

    return ABSOLUTE_PATH.sub(cut, text), left


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "files", nargs="*", default=list(DEFAULT_FILES), help="text files to rewrite in place"
    )
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a file would change")
    args = parser.parse_args(argv)
    status = 0
    for name in args.files:
        path = Path(name)
        text = path.read_text(encoding="utf-8")
        new, left = relativize(text)
        for p in left:
            print(
                f"{name}: absolute path outside the checkout's folders, left as it is: {p}", file=sys.stderr
            )
            status = 1
        if new != text:
            if args.check:
                print(f"{name}: holds absolute paths", file=sys.stderr)
                status = 1
            else:
                path.write_text(new, encoding="utf-8")
                print(f"{name}: rewritten")
    return status


if __name__ == "__main__":
    sys.exit(main())
