"""Fuzz the ``fts-gym`` command line: every subcommand, with random options and values.

The only allowed outcomes of ``fts_gym.cli.main(argv)``: exit status 0, 1 or 2 (argparse's
usage errors included), with a last stderr line saying ``error:`` for 2, or reaching the work
the command starts once its arguments are checked. That work (training, comparing, scoring,
collecting, tuning, benchmarking, drawing) is replaced by a stub that raises :class:`ReachedWork`,
so a valid command line costs its checks only; an exception of any other kind is what a user
would see as a traceback, and fails the test. Every path is relative to a fresh folder per
example, the working directory of the call. The number of examples is the hypothesis
profile's (``tests/conftest.py``; ``HYPOTHESIS_PROFILE=long`` for a long local run).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
from pathlib import Path
from typing import Any

import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from fts_gym.cli import build_parser, main

pytest.importorskip("stable_baselines3")

#: Module -> the names of the work its commands start once their arguments are checked.
WORK = {
    "fts_gym.cli.learn": ("run_comparison", "train_planned", "start_or_resume"),
    "fts_gym.cli.pretrained": ("run_pretrained", "export_models"),
    "fts_gym.cli.evaluate": ("run_baselines",),
    "fts_gym.benchmark.plots": ("make_figures",),
    "fts_gym.cli.robustness": ("run_robustness",),
    "fts_gym.cli.data": ("collect_expert_dataset", "run_study"),
    "fts_gym.cli.tools": ("run_bench", "tune_expert_main"),
    "fts_gym.cli.score": ("score_envs", "reference_cards"),
}


class ReachedWork(Exception):
    """The command line passed every check and its work would start now."""


def _stub(*args: Any, **kwargs: Any) -> Any:
    raise ReachedWork


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("fts-gym has no subcommands")


PARSER = build_parser()
SUBCOMMANDS = _subcommands(PARSER)

# Values by what an option names (its dest); every path is relative to the example's folder.
PATHS = [
    "",
    ".",
    "..",
    "x",
    "out",
    "a/b",
    "missing.yml",
    "nope.json",
    "a file",
    "a dir",
    "a link",
    "a dir/x.json",
]
ENVS = ["all", "ScalarTracking-v0", "LinearSystem-v0", "fts_gym/NIntegrator-v0", "Nope-v0", "", "Scalar"]
ENVS += ["ScalarTracking-v0,LinearSystem-v0", "ObstacleReaching-v0"]
JSONS = ['{"dt": 0.02}', '{"dt": -1}', '{"dt": 400}', "[1]", "{", '{"n": 5000}', "null", '{"dt": NaN}']
JSONS += ['{"perturbation": {"mismatch": 2}}', '{"bc_coef": "x"}', '{"x": 1}', "{}", '"' + "x" * 300 + '"']
NUMBERS = ["0", "1", "2", "3", "-1", "1.5", "1e3", "nan", "inf", "", "abc", "99999999999999999999", "0x10"]
NUMBERS += [" 3", "3,4", "0,1,0", "0,1", "64", "256"]
TEXT = [
    "ppo",
    "sac",
    "ppo,sac",
    "ppo+filter",
    "nope",
    "auto",
    "127.0.0.1:1",
    "x",
    "expert",
    "tuned",
    "é",
    "-",
]
PATH_DESTS = {
    "out",
    "models",
    "results",
    "scratch_models",
    "datasets",
    "hyperparams",
    "study_path",
    "output",
    "vecnormalize",
    "card_dirs",
    "cards",
}


def _values_for(action: argparse.Action) -> st.SearchStrategy[str]:
    dest = action.dest
    if action.choices:
        return st.one_of(st.sampled_from([str(c) for c in action.choices]), st.sampled_from(TEXT))
    if dest in PATH_DESTS:
        return st.sampled_from(PATHS)
    if dest == "env":
        return st.sampled_from(ENVS)
    if "kwargs" in dest or dest in ("gains", "init_options"):
        return st.one_of(st.sampled_from(JSONS), st.sampled_from(NUMBERS))
    return st.one_of(st.sampled_from(NUMBERS), st.sampled_from(TEXT), st.sampled_from(JSONS))


@st.composite
def command_lines(draw: Any) -> list[str]:
    """A subcommand and some of its options (flags, choices, numbers, JSON, paths), in random order."""
    name = draw(st.sampled_from(sorted(SUBCOMMANDS)))
    sub = SUBCOMMANDS[name]
    optional = [a for a in sub._actions if a.option_strings and a.dest != "help"]
    positional = [a for a in sub._actions if not a.option_strings]
    chosen = (
        draw(st.lists(st.sampled_from(optional), unique_by=lambda a: a.dest, max_size=6)) if optional else []
    )
    required = [a for a in optional if a.required and a not in chosen]
    if required and draw(st.booleans()):  # mostly give the required ones, sometimes not
        chosen += required
    argv = [name]
    for action in draw(st.permutations(chosen)):
        flag = draw(st.sampled_from(action.option_strings))
        if action.nargs == 0:
            argv.append(flag)
        elif action.nargs in ("+", "*"):
            argv += [flag, *draw(st.lists(_values_for(action), min_size=1, max_size=3))]
        else:
            argv += [flag, draw(_values_for(action))]
    for action in positional:
        argv += draw(st.lists(_values_for(action), max_size=2))
    return argv


def _folder(base: Path) -> Path:
    """A fresh example folder with a file, a folder and a dangling symlink the paths above name."""
    root = Path(os.path.realpath(base))
    n = len(list(root.iterdir()))
    cwd = root / f"example{n}" / "cwd"  # ".." stays inside the example
    (cwd / "a dir").mkdir(parents=True)
    (cwd / "a file").write_text("not a yaml: [\n")
    (cwd / "a link").symlink_to(cwd / "nowhere")
    return cwd


@given(argv=command_lines())
def test_fuzz_the_command_line(argv: list[str], tmp_path_factory: pytest.TempPathFactory) -> None:
    base = tmp_path_factory.getbasetemp() / "cli_fuzz"
    base.mkdir(exist_ok=True)
    cwd = _folder(base)
    err = io.StringIO()
    here = os.getcwd()
    with pytest.MonkeyPatch.context() as mp:
        for module, names in WORK.items():
            for name in names:
                mp.setattr(f"{module}.{name}", _stub)
        mp.setenv("MINARI_DATASETS_PATH", str(cwd / "minari"))
        mp.delenv("RAY_ADDRESS", raising=False)
        os.chdir(cwd)
        try:
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                try:
                    status: Any = main(argv)
                except SystemExit as exc:  # argparse: 2 for a usage error, 0 for --help
                    status = exc.code
                except ReachedWork:
                    status = "work"
        finally:
            os.chdir(here)
    text = err.getvalue()
    event(f"{argv[0]}: {status}")  # pytest --hypothesis-show-statistics: how far the examples got
    assert status in (0, 1, 2, "work"), (argv, status, text)
    assert "Traceback" not in text, (argv, text)
    if status == 2:
        assert text.strip() and "error:" in text.strip().splitlines()[-1], (argv, text)
    outside = sorted(p.name for p in base.iterdir() if not p.name.startswith("example"))
    assert not outside, (argv, outside)  # nothing written beside the example folders
