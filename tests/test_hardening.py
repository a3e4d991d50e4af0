"""Regression tests of faults found by an adversarial review: each failed before its fix.

Each test names the fault it guards by what it does; a refusal is a named
exception (``ValueError``, ``TypeError``) from Python, or exit status 2 and
one line from the CLI, raised before any work is done.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import fts_gym  # noqa: F401  (registers the envs)

SCAL = "fts_gym/ScalarTracking-v0"


# ---------------------------------------------------------------------- float64 range of the exact steps
def _run_finite(env: gym.Env, action: float, steps: int = 40) -> None:
    """Step ``env`` with a constant action; every observation, reward and error norm stays finite."""
    env.reset(seed=0)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(np.full(env.action_space.shape, action))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward), (obs, reward)
        assert math.isfinite(info["error_norm"])
        if terminated or truncated:
            break


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dt": 400.0},
        {"dt": 139.0, "b": 1e30, "action_scale": 1e30},
        {"dt": 400.0, "perturbation": {"mismatch": 0.95}},
        {"dt": 50.0, "perturbation": {"mismatch": 0.5, "randomize_mismatch": True}},
    ],
)
def test_scalar_tracking_refuses_a_step_that_leaves_float64(kwargs: dict) -> None:
    """dt = 400 gave an observation of 2.9e173 and a NaN reward; a mismatch gave an OverflowError."""
    with pytest.raises(ValueError, match=r"ScalarTrackingEnv: .*dt = .* one-period step"):
        gym.make(SCAL, **kwargs)


def test_scalar_tracking_vector_env_refuses_the_same_step() -> None:
    with pytest.raises(ValueError, match="dt = 400.0"):
        gym.make_vec(SCAL, num_envs=2, vectorization_mode="vector_entry_point", dt=400.0)


@given(
    env_id=st.sampled_from(["ScalarTracking-v0", "LinearSystem-v0", "NIntegrator-v0", "UnicycleTracking-v0"]),
    dt=st.floats(1e-3, 1e3),
    scale=st.floats(1e-3, 1e30),
    mismatch=st.one_of(st.none(), st.floats(-0.95, 0.95)),
    action=st.sampled_from([-1.0, 1.0]),
)
def test_every_env_accepts_only_parameters_whose_steps_stay_finite(
    env_id: str, dt: float, scale: float, mismatch: float | None, action: float
) -> None:
    kwargs: dict = {"dt": dt, "action_scale": scale}
    if mismatch is not None:
        kwargs["perturbation"] = {"mismatch": mismatch}
    try:
        env = gym.make(f"fts_gym/{env_id}", disable_env_checker=True, **kwargs)
    except ValueError:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow on the way either
        _run_finite(env, action)


# ---------------------------------------------------------------------- bounded YAML, one-line syntax errors
def _billion_laughs() -> str:
    text = 'a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    names = "abcdefghi"
    for prev, name in zip(names, names[1:]):
        text += f"{name}: &{name} [{', '.join([f'*{prev}'] * 9)}]\n"
    return text


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (_billion_laughs(), r"bomb.yml':\d+:\d+: more than 200000 nodes once its aliases are expanded"),
        ("x: " + "[" * 5000 + "]" * 5000 + "\n", r"bomb.yml':1:\d+: nested deeper than 64 levels"),
        ("a: &a 1\nb: [" + ", ".join(["*a"] * 300) + "]\n", r"more than 256 aliases"),
        ("#" * ((1 << 20) + 1), r"bomb.yml' is larger than 1048576 bytes"),
    ],
    ids=["billion-laughs", "depth", "aliases", "size"],
)
def test_hyperparameter_yaml_is_bounded(tmp_path, text: str, expected: str) -> None:
    """A 635-byte file of nested anchors made compare grow memory without bound."""
    from fts_gym.training.hyperparams import load_hyperparams_file

    path = tmp_path / "bomb.yml"
    path.write_text(text)
    with pytest.raises(ValueError, match=expected):
        load_hyperparams_file(path)


def test_hyperparameter_yaml_syntax_error_is_one_line_with_file_line_and_column(tmp_path, capsys) -> None:
    """A syntax error printed four lines of parser internals."""
    from fts_gym.cli import main

    path = tmp_path / "syntax.yml"
    path.write_text("x:\n  a: [1, 2\n  b: 3\n")
    assert (
        main(["train", "ScalarTracking-v0", "--hyperparams", str(path), "--out", str(tmp_path / "out")]) == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"{str(path)!r}:3:4: invalid YAML: expected ',' or ']', but got ':'" in err
    assert not (tmp_path / "out").exists()


def test_the_committed_hyperparameter_files_pass_the_yaml_limits() -> None:
    from fts_gym.training.hyperparams import load_hyperparams_file

    for algo in ("ppo", "sac", "ppo_lagrangian"):
        assert load_hyperparams_file(None, algo)
