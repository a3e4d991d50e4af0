"""Regression tests of faults found by an adversarial review: each failed before its fix.

Each test names the fault it guards by what it does; a refusal is a named
exception (``ValueError``, ``TypeError``) from Python, or exit status 2 and
one line from the CLI, raised before any work is done.
"""

from __future__ import annotations

import math
import re
import warnings
from typing import Any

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
        load_hyperparams_file("fts_gym/LinearSystem-v0", path)


def test_hyperparameter_yaml_syntax_error_is_one_line_with_file_line_and_column(tmp_path, capsys) -> None:
    """A syntax error printed four lines of parser internals."""
    from fts_gym.cli import main

    path = tmp_path / "syntax.yml"
    path.write_text("x:\n  a: [1, 2\n  b: 3\n")
    assert (
        main(
            [
                "train",
                "--env",
                "ScalarTracking-v0",
                "--hyperparams",
                str(path),
                "--out",
                str(tmp_path / "out"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"{str(path)!r}:3:4: invalid YAML: expected ',' or ']', but got ':'" in err
    assert not (tmp_path / "out").exists()


def test_the_committed_hyperparameter_files_pass_the_yaml_limits() -> None:
    from fts_gym.training.hyperparams import load_hyperparams_file

    for env_id in fts_gym.ENV_IDS:
        assert load_hyperparams_file(env_id)


# ---------------------------------------------------------------------- policy_kwargs by name
_TINY_PPO = {"n_timesteps": 128, "n_steps": 64, "batch_size": 32, "n_epochs": 1}


@pytest.mark.parametrize(
    ("policy_kwargs", "activation", "net_arch"),
    [
        ("dict(net_arch=[8], activation_fn=nn.Tanh)", "Tanh", [8]),
        (
            "dict(net_arch=dict(pi=[8], vf=[4, 4]), activation_fn=th.nn.ReLU)",
            "ReLU",
            {"pi": [8], "vf": [4, 4]},
        ),
        ({"net_arch": [8, 8], "activation_fn": "nn.ELU"}, "ELU", [8, 8]),
        ({"activation_fn": "torch.nn.SiLU"}, "SiLU", None),
        ({"activation_fn": "Tanh", "net_arch": {"pi": [4], "qf": [4]}}, "Tanh", {"pi": [4], "qf": [4]}),
    ],
)
def test_policy_kwargs_name_activations_and_net_arch_as_sb3_documents(
    policy_kwargs: object, activation: str, net_arch: object
) -> None:
    from torch import nn

    from fts_gym.training.hyperparams import interpret

    kwargs = interpret({"n_timesteps": 1, "policy_kwargs": policy_kwargs}).algo_kwargs["policy_kwargs"]
    assert kwargs["activation_fn"] is getattr(nn, activation)
    assert kwargs.get("net_arch") == net_arch


@pytest.mark.parametrize(
    ("policy_kwargs", "expected"),
    [
        ({"activation_fn": "nn.Nope"}, "activation_fn must name a torch.nn activation.*'nn.Nope'"),
        ({"activation_fn": "os.system"}, "activation_fn .*'os.system'"),
        ({"activation_fn": 5}, "activation_fn .*got 5"),
        ({"net_arch": [64, -1]}, r"net_arch must be .*\[64, -1\]"),
        ({"net_arch": {"pi": [8], "critic": [8]}}, "net_arch .*'critic'"),
        ({"net_arch": [True]}, r"net_arch .*\[True\]"),
    ],
)
def test_policy_kwargs_refuse_unknown_activations_and_malformed_net_arch(
    policy_kwargs: dict, expected: str
) -> None:
    from fts_gym.training.hyperparams import interpret

    with pytest.raises(ValueError, match=expected):
        interpret({"n_timesteps": 1, "policy_kwargs": policy_kwargs})


def test_a_model_with_an_activation_class_trains_resumes_and_loads_safely(tmp_path) -> None:
    """activation_fn: nn.Tanh (rl-zoo3's form) crashed train at its first checkpoint, compare and --resume."""
    from torch import nn

    from fts_gym.training.safe_load import load_run_model
    from fts_gym.training.train import train

    hp = dict(_TINY_PPO, policy_kwargs="dict(net_arch=[8], activation_fn=nn.Tanh)")
    first = train(SCAL, hyperparams=hp, out=tmp_path, timesteps=64, checkpoint_every=64)
    total = 2 * first.num_timesteps
    resumed = train(SCAL, hyperparams=hp, out=tmp_path, timesteps=total, checkpoint_every=64, resume=True)
    assert resumed.resumed_from == first.num_timesteps and resumed.num_timesteps == total
    model = load_run_model(resumed.run_dir)
    assert isinstance(model.policy.mlp_extractor.policy_net[1], nn.Tanh)


def test_a_model_is_not_loaded_with_policy_kwargs_other_than_its_own(tmp_path) -> None:
    from fts_gym.training.hyperparams import interpret
    from fts_gym.training.safe_load import load_model
    from fts_gym.training.train import train

    hp = dict(_TINY_PPO, policy_kwargs="dict(net_arch=[8], activation_fn=nn.Tanh)")
    run = train(SCAL, hyperparams=hp, out=tmp_path, timesteps=64, checkpoint_every=64)
    other = interpret(dict(hp, policy_kwargs="dict(net_arch=[8], activation_fn=nn.ReLU)"))
    env = gym.make(SCAL)
    with pytest.raises(ValueError, match="'policy_kwargs' has no trusted replacement"):
        load_model(run.model_path, "ppo", other, env.observation_space, env.action_space)


# ---------------------------------------------------------------------- pretrained policy files
def _copy_shipped_policy(tmp_path, env: str = "ScalarTracking-v0", stem: str = "ppo_seed0"):
    """A shipped policy's JSON (parsed) and npz, copied to ``tmp_path``; returns (spec, json path, npz path)."""
    import json
    import shutil

    from fts_gym.policies import policies_dir

    folder = policies_dir() / env
    shutil.copy(folder / f"{stem}.npz", tmp_path / f"{stem}.npz")
    spec = json.loads((folder / f"{stem}.json").read_text())
    return spec, tmp_path / f"{stem}.json", tmp_path / f"{stem}.npz"


def _write_policy(spec: dict, path, npz_path=None) -> None:
    import hashlib
    import json

    if npz_path is not None:
        spec["weights"] = npz_path.name
        spec["weights_sha256"] = hashlib.sha256(npz_path.read_bytes()).hexdigest()
    path.write_text(json.dumps(spec))


def _drop(spec: dict, *keys: str) -> dict:
    target = spec
    for key in keys[:-1]:
        target = target[key]
    del target[keys[-1]]
    return spec


def _set(spec: dict, value: object, *keys: str) -> dict:
    target = spec
    for key in keys[:-1]:
        target = target[key]
    target[keys[-1]] = value
    return spec


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda s: _drop(s, "env_id"), "no field 'env_id'"),
        (lambda s: _drop(s, "network"), "no field 'network'"),
        (
            lambda s: _set(s, "a string", "observation"),
            "'observation' must be of type Mapping, got 'a string'",
        ),
        (lambda s: _set(s, "three", "action", "dim"), "'action.dim' must be of type int, got 'three'"),
        (lambda s: _set(s, [{"bias": "x"}], "network", "layers"), r"no field 'network.layers\[0\].weight'"),
        (lambda s: _set(s, True, "seed"), "'seed' must be of type int, got True"),
        (lambda s: _set(s, [5.0], "action", "low"), r"action.low must be <= action.high .*\[5.0\]"),
    ],
)
def test_a_malformed_policy_json_is_one_named_error(tmp_path, edit, expected: str) -> None:
    """A malformed policy JSON gave a KeyError traceback (exit 1, the status of 'did not learn')."""
    from fts_gym.policies import PretrainedPolicy

    spec, json_path, npz_path = _copy_shipped_policy(tmp_path)
    _write_policy(edit(spec), json_path, npz_path)
    with pytest.raises(ValueError, match=expected):
        PretrainedPolicy.load(json_path)


def test_a_zero_variance_normalization_is_refused(tmp_path) -> None:
    """var 0 with epsilon 0 divided by zero: NaN actions."""
    from fts_gym.policies import PretrainedPolicy

    spec, json_path, npz_path = _copy_shipped_policy(tmp_path, "ObstacleReaching-v0", "ppo+filter_seed0")
    norm = spec["observation"]["normalize"]
    assert norm is not None
    norm["var"] = [0.0] * len(norm["var"])
    norm["epsilon"] = 0.0
    _write_policy(spec, json_path, npz_path)
    with pytest.raises(ValueError, match=r"var \+ epsilon must be > 0 .*var\[0\] = 0.0"):
        PretrainedPolicy.load(json_path)


def test_the_compare_pretrained_cli_reports_a_malformed_policy_in_one_line(tmp_path, capsys) -> None:
    from fts_gym.training.compare_pretrained import pretrained_specs

    spec, json_path, npz_path = _copy_shipped_policy(tmp_path)
    _write_policy(_drop(spec, "action"), json_path, npz_path)
    folder = tmp_path / "root" / "ScalarTracking-v0"
    folder.mkdir(parents=True)
    json_path.rename(folder / json_path.name)
    npz_path.rename(folder / npz_path.name)
    with pytest.raises(ValueError, match="no field 'action'"):
        pretrained_specs([SCAL], 1, 0, tmp_path / "root")


def test_a_policy_npz_reads_only_the_named_arrays_within_a_size_limit(tmp_path) -> None:
    """A zip bomb in the npz: members the policy never uses were decompressed."""
    import zipfile

    from fts_gym.policies import PretrainedPolicy, pretrained

    spec, json_path, npz_path = _copy_shipped_policy(tmp_path)
    # An unused member of 64 MiB of zeros (compresses to about 64 kB): never read.
    with zipfile.ZipFile(npz_path, "a", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("bomb.npy", b"\0" * (64 << 20))
    _write_policy(spec, json_path, npz_path)
    policy = PretrainedPolicy.load(json_path)
    assert np.all(np.isfinite(policy(np.zeros(policy.obs_dim))))

    # A named member past the limit is refused before it is decompressed.
    layer = spec["network"]["layers"][0]
    layer["weight"] = "bomb"
    _write_policy(spec, json_path, npz_path)
    with pytest.raises(
        ValueError,
        match=f"array 'bomb' is {64 << 20} bytes uncompressed .*at most {pretrained.MAX_ARRAY_BYTES}",
    ):
        PretrainedPolicy.load(json_path)


def test_a_pickled_pth_given_as_weights_is_refused_by_name(tmp_path) -> None:
    """A pickled .pth where the npz weights go gave a traceback."""
    import torch

    from fts_gym.policies import PretrainedPolicy

    spec, json_path, _ = _copy_shipped_policy(tmp_path)
    pth = tmp_path / "policy.pth"
    torch.save({"weight": torch.zeros(2, 2)}, pth)
    _write_policy(spec, json_path, pth)
    with pytest.raises(ValueError, match=r"weights 'policy.pth' is a pickled file \(.pth\); only .npz"):
        PretrainedPolicy.load(json_path)
    # Under an .npz name, the pickle inside is still not read.
    disguised = tmp_path / "policy.npz"
    pth.rename(disguised)
    _write_policy(spec, json_path, disguised)
    with pytest.raises(ValueError, match="names array .* that the weights do not hold"):
        PretrainedPolicy.load(json_path)


# ---------------------------------------------------------------------- wrapper kwargs, nested input, quotes, read-only references
OBS = "fts_gym/ObstacleReaching-v0"


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"gamma": "0.99", "error_weight": 1.0}, "gamma must be a real number.*'0.99'"),
        ({"gamma": True, "error_weight": 1.0}, "gamma must be a real number.*True"),
        ({"gamma": 0.99, "error_weight": 1.0, "max_error": "big"}, "max_error must be a number > 0.*'big'"),
        ({"gamma": 0.99, "error_weight": 1.0, "max_error": math.nan}, "max_error must be a number > 0.*nan"),
    ],
)
def test_potential_shaping_refuses_nan_strings_and_bools(kwargs: dict, expected: str) -> None:
    from fts_gym.wrappers import PotentialShaping

    with pytest.raises(ValueError, match=expected):
        PotentialShaping(gym.make(OBS), **kwargs)


def test_safety_filter_margin_is_bounded() -> None:
    from fts_gym.wrappers import SafetyFilter

    with pytest.raises(ValueError, match="margin must be finite, >= 0 and at most 1e.30.*1e.300"):
        SafetyFilter(gym.make(OBS), 1e300)


@pytest.mark.parametrize(
    "wrapper",
    [
        {"gymnasium.wrappers.ClipReward": {"min_reward": math.nan}},
        {"fts_gym.wrappers.PotentialShaping": {"gamma": 0.99, "error_weight": math.nan}},
        {"fts_gym.wrappers.PotentialShaping": {"gamma": 0.99, "error_weight": 1.0, "max_error": -math.inf}},
    ],
)
def test_hyperparameter_env_wrapper_kwargs_refuse_nan(wrapper: dict) -> None:
    """A YAML .nan reached ClipReward and PotentialShaping unchecked."""
    from fts_gym.training.hyperparams import interpret

    with pytest.raises(ValueError, match="takes finite numbers"):
        interpret({"n_timesteps": 1, "gamma": 0.99, "env_wrapper": [wrapper]})


def test_hyperparameter_env_wrapper_keeps_an_infinite_max_error() -> None:
    from fts_gym.training.hyperparams import interpret

    wrapper = {
        "fts_gym.wrappers.PotentialShaping": {"gamma": 0.99, "error_weight": 1.0, "max_error": math.inf}
    }
    hp = interpret({"n_timesteps": 1, "gamma": 0.99, "env_wrapper": [wrapper]})
    assert hp.env_wrappers[0][1]["max_error"] == math.inf


def test_a_self_nested_initial_state_is_a_value_error_not_a_recursion_error() -> None:
    nested: list = [1.0]
    nested.append(nested)
    env = gym.make(SCAL)
    with pytest.raises(
        ValueError, match=r"initial_state must be an array of 1 numbers, got \[1.0, \[...\]\]"
    ):
        env.reset(options={"initial_state": nested})
    deep: list = [1.0]
    for _ in range(10_000):
        deep = [deep]
    with pytest.raises(ValueError, match="initial_state must be an array"):
        env.reset(options={"initial_state": deep})


def test_a_shared_row_is_not_mistaken_for_self_nesting() -> None:
    from fts_gym.core.validation import is_real_array_like

    row = [1.0, 2.0]
    assert is_real_array_like([row, row, row])


def test_a_huge_value_is_quoted_truncated_in_one_short_line() -> None:
    """A 15 MB initial_state echoed itself whole into the error line."""
    env = gym.make(SCAL)
    with pytest.raises(ValueError) as info:
        env.reset(options={"initial_state": ["x" * 15_000_000]})
    message = str(info.value)
    assert len(message) < 400 and "\n" not in message
    assert "... (15000004 characters)" in message


def test_quote_truncates_and_survives_a_broken_repr() -> None:
    from fts_gym.core.validation import QUOTE_LIMIT, quote

    class Broken:
        def __repr__(self) -> str:
            raise RuntimeError("no repr")

    assert len(quote("y" * 10_000)) < QUOTE_LIMIT + 40
    assert quote(Broken()) == "<Broken object>"
    assert quote([1, 2]) == "[1, 2]"


@pytest.mark.parametrize("action", [["0.5", "0.5"], [True, False], [0.5 + 1j, 0.0], np.array(["1", "0"])])
def test_safety_filter_refuses_strings_bools_and_complex_actions(action: object) -> None:
    from fts_gym.wrappers import SafetyFilter

    env = SafetyFilter(gym.make(OBS))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="SafetyFilter: action must be real numbers"):
        env.step(action)


def test_safety_filter_vector_refuses_string_actions() -> None:
    from fts_gym.wrappers import SafetyFilterVector

    venv = SafetyFilterVector(gym.make_vec(OBS, num_envs=2, vectorization_mode="vector_entry_point"))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="SafetyFilterVector: actions must be real numbers"):
        venv.step([["0.5", "0.5"], ["0.5", "0.5"]])


@pytest.mark.parametrize(
    ("reference", "attribute"),
    [("circle", "radius"), ("figure_eight", "rate"), ("line", "velocity"), ("sinusoid", "speed_bound")],
)
def test_an_envs_reference_is_read_only(reference: str, attribute: str) -> None:
    """Changing env.reference.radius was silently ignored (the env had tabulated the reference)."""
    env = gym.make("fts_gym/UnicycleTracking-v0", reference=reference).unwrapped
    with pytest.raises(AttributeError, match=f"{attribute} is fixed at construction"):
        setattr(env.reference, attribute, 5.0)


@pytest.mark.parametrize(
    ("env_id", "name"), [(OBS, "goal"), (OBS, "obstacle"), ("fts_gym/LinearSystem-v0", "A")]
)
def test_an_envs_arrays_are_read_only(env_id: str, name: str) -> None:
    env = gym.make(env_id).unwrapped
    with pytest.raises(ValueError, match="read-only"):
        getattr(env, name)[0] = 5.0


# ---------------------------------------------------------------------- CI
def test_ci_run_fails_when_pytest_collects_no_tests(tmp_path) -> None:
    """pytest's exit status 5 (no tests collected) was reported as success."""
    import os
    import shutil
    import subprocess
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / ".ci" / "run"
    (tmp_path / ".ci").mkdir()
    shutil.copy(script, tmp_path / ".ci" / "run")
    fake = tmp_path / "python"
    # Every step succeeds but pytest, which collects nothing.
    fake.write_text(
        '#!/usr/bin/env bash\nif [ "$1 $2" = "-m pytest" ]; then echo "no tests ran in 0.01s"; exit 5; fi\n'
        'if [ "$1" = "--version" ]; then echo "Python 3"; fi\nexit 0\n'
    )
    fake.chmod(0o755)
    env = dict(os.environ, PYTHON=str(fake), CI="true")
    result = subprocess.run(
        ["bash", str(tmp_path / ".ci" / "run")], capture_output=True, text=True, env=env, timeout=60
    )
    assert result.returncode == 5, result.stdout + result.stderr
    assert "collected no tests" in result.stderr


# ---------------------------------------------------------------------- CLI arguments
def test_a_huge_timesteps_is_blamed_on_the_budget_not_the_seed(tmp_path, capsys) -> None:
    from fts_gym.cli import main

    out = tmp_path / "out"
    assert (
        main(
            ["train", "--env", "ScalarTracking-v0", "--timesteps", "99999999999999999999", "--out", str(out)]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "budget of 100000000000000000000 steps (timesteps 99999999999999999999)" in err
    assert "seed must be" not in err and err.count("\n") == 1


@pytest.mark.parametrize("dataset_id", ["../x-v0", "/abs/x-v0", "a//b-v0", "a/../b-v0", "name", "é/x-v0", 5])
def test_a_dataset_id_follows_minaris_grammar_and_stays_under_the_root(tmp_path, dataset_id: object) -> None:
    """collect --dataset-id "../x" created folders outside --out."""
    from fts_gym.datasets import collect_expert_dataset

    root = tmp_path / "root"
    with pytest.raises(ValueError, match="dataset_id must follow Minari's grammar"):
        collect_expert_dataset(SCAL, 1, root=root, dataset_id=dataset_id)  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_tune_expert_takes_the_short_env_name(tmp_path, capsys) -> None:
    """tune-expert refused ScalarTracking-v0, which every other command accepts."""
    from fts_gym.cli import main
    from fts_gym.cli._common import check_env_id

    assert check_env_id("ScalarTracking-v0") == SCAL
    # The name passes; the run then stops at the --output check, before any trial.
    assert main(["tune-expert", "--env", "ScalarTracking-v0", "--output", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown env id" not in err and "--output" in err


def test_robustness_refuses_a_models_folder_that_does_not_exist(tmp_path, capsys) -> None:
    """robustness --models /nonexistent exited 0 having evaluated no model."""
    from fts_gym.cli import main

    out = tmp_path / "out"
    argv = [
        "robustness",
        "--env",
        "ScalarTracking-v0",
        "--models",
        str(tmp_path / "nope"),
        "--default-sweep",
        "--out",
        str(out),
    ]
    assert main(argv) == 2
    assert "is not a directory of trained runs" in capsys.readouterr().err
    assert not out.exists()


# ---------------------------------------------------------------------- sizes past a documented limit
@pytest.mark.parametrize(
    ("env_id", "kwargs", "message"),
    [
        ("fts_gym/NIntegrator-v0", {"n": 5000}, "n must be at most 64"),
        ("fts_gym/LinearSystem-v0", {"n": 65, "random_system_seed": 0}, "n must be at most 64"),
        ("fts_gym/ObstacleReaching-v0", {"n": 100}, "n must be at most 64"),
    ],
)
def test_state_dimensions_past_the_limit_are_refused_at_once(env_id: str, kwargs: dict, message: str) -> None:
    import gymnasium as gym

    with pytest.raises(ValueError, match=message):
        gym.make(env_id, **kwargs)


def test_a_vector_env_past_the_sub_env_limit_is_refused_before_allocating() -> None:
    import gymnasium as gym

    with pytest.raises(ValueError, match="num_envs must be at most 65536"):
        gym.make_vec(
            "fts_gym/ObstacleReaching-v0", num_envs=10_000_000, vectorization_mode="vector_entry_point"
        )


def test_a_run_found_twice_counts_once(tmp_path) -> None:
    import json

    from fts_gym.experiments.robustness import find_runs

    run = tmp_path / "models" / "ScalarTracking-v0" / "seed_0"
    run.mkdir(parents=True)
    (run / "model.zip").write_bytes(b"")
    (run / "config.json").write_text(json.dumps({"env_id": SCAL, "algo": "ppo", "seed": 0}))
    models = tmp_path / "models"
    assert len(find_runs([models, models, models / "ScalarTracking-v0"], SCAL)) == 1


@pytest.mark.parametrize("command", [["compare"], ["export"]])
def test_a_seed_given_twice_is_refused_not_counted_twice(command: list[str], tmp_path, capsys) -> None:
    from fts_gym.cli import main

    out = tmp_path / "out"
    assert main([*command, "--env", "ScalarTracking-v0", "--seeds", "0,1,0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--seeds lists 0 more than once" in err
    assert not out.exists()


@pytest.mark.parametrize("obstruction", ["dangling link", "directory"])
def test_an_output_file_place_taken_is_refused_before_the_work(obstruction: str, tmp_path, capsys) -> None:
    from fts_gym.cli import main

    out = tmp_path / "out"
    out.mkdir()
    if obstruction == "directory":
        (out / "comparison.md").mkdir()
    else:
        (out / "comparison.md").symlink_to(tmp_path / "nowhere")
    argv = ["compare", "--pretrained", "--env", "ScalarTracking-v0", "--episodes", "2", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'comparison.md'" in err
    assert sorted(p.name for p in out.iterdir()) == ["comparison.md"]  # nothing else was written


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--study-path", "https://example.org/studies.db", "not a URL"),
        ("--study-path", "sqlite:///x.db", "not a URL"),
        ("--output", "{tmp}", "is a directory"),
        ("--study-path", "{tmp}", "is a directory"),
    ],
)
def test_tune_expert_checks_its_paths_before_the_study(option, value, message, tmp_path, capsys) -> None:
    from fts_gym.cli import main

    argv = [
        "tune-expert",
        "--env",
        "ScalarTracking-v0",
        option,
        value.format(tmp=tmp_path),
        "--n-trials",
        "1",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


@pytest.mark.parametrize("mode", ["NEXT_STEP", "SAME_STEP", "DISABLED"])
def test_the_documented_autoreset_mode_example_works(mode: str) -> None:
    """The documented form (docs/tasks.md): ``autoreset_mode`` as a keyword of ``make_vec`` for the vector entry point."""
    import gymnasium as gym

    envs = gym.make_vec(
        "fts_gym/LinearSystem-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode=getattr(gym.vector.AutoresetMode, mode),
    )
    assert envs.metadata["autoreset_mode"] == getattr(gym.vector.AutoresetMode, mode)
    envs.reset(seed=0)
    envs.close()


def test_a_folder_named_like_a_dataset_id_does_not_shadow_the_dataset(tmp_path, monkeypatch) -> None:
    pytest.importorskip("minari")
    from fts_gym.datasets import open_dataset

    decoy = tmp_path / "fts_gym" / "LinearSystem" / "expert-v0" / "data"
    decoy.mkdir(parents=True)  # an empty folder with the committed dataset's id as its path
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "no-minari-root"))
    dataset = open_dataset("fts_gym/LinearSystem/expert-v0")
    assert dataset.total_episodes > 0  # the committed dataset, not the empty folder


# ---------------------------------------------------------------------- Ray: an unreachable cluster
def _closed_port() -> int:
    """A loopback port nothing listens on (bound, then released)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("scheme", ["", "ray://"])
def test_compare_on_an_unreachable_ray_address_is_one_line_naming_it(scheme: str, tmp_path, capsys) -> None:
    """--backend ray --address 127.0.0.1:1 hung for ever inside ray.init."""
    pytest.importorskip("ray")
    from fts_gym.cli import main

    address = f"{scheme}127.0.0.1:{_closed_port()}"
    out = tmp_path / "out"
    argv = [
        "compare",
        "--env",
        "ScalarTracking-v0",
        "--backend",
        "ray",
        "--address",
        address,
        "--out",
        str(out),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot reach a Ray cluster at address {address!r}" in err
    assert not out.exists()


def test_ray_address_auto_without_a_cluster_is_one_line(tmp_path, capsys, monkeypatch) -> None:
    """--address auto without a cluster printed Ray's traceback and exited 1."""
    pytest.importorskip("ray")
    import ray._private.services as services

    from fts_gym.cli import main

    def no_cluster(address: str, temp_dir: str | None = None) -> str:
        raise ConnectionError(
            "Could not find any running Ray instance."
        )  # Ray's answer on a node without one

    # Other Ray instances may run on the machine (other tests, other users): Ray's lookup is made to find none.
    monkeypatch.setattr(services, "canonicalize_bootstrap_address_or_die", no_cluster)
    argv = [
        "compare",
        "--env",
        "ScalarTracking-v0",
        "--backend",
        "ray",
        "--address",
        "auto",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Ray cluster runs on this node for address 'auto'" in err


def test_ray_address_auto_resolves_through_ray_address_and_is_probed(tmp_path, capsys, monkeypatch) -> None:
    pytest.importorskip("ray")
    from fts_gym.cli import main

    port = _closed_port()
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")  # what 'auto' resolves to first
    argv = [
        "compare",
        "--env",
        "ScalarTracking-v0",
        "--backend",
        "ray",
        "--address",
        "auto",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 2
    # Ray's lookup names this node by its address, not by 127.0.0.1
    assert re.search(rf"cannot reach a Ray cluster at address 'auto' \(\S+:{port}\)", capsys.readouterr().err)


@pytest.mark.parametrize("address", ["foo", "host:0", "host:99999", ":6379", "ray://"])
def test_a_malformed_ray_address_is_refused_by_name(address: str) -> None:
    from fts_gym.training.ray_runner import check_ray_address

    with pytest.raises(ValueError, match=f"got {address!r}"):
        check_ray_address(address)


def test_the_ray_probe_times_out_and_passes_a_listening_port(monkeypatch) -> None:
    import socket

    from fts_gym.training import ray_runner

    with socket.socket() as server:  # a port that accepts: the probe passes (ray.init then talks to it)
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        ray_runner.check_ray_address(f"127.0.0.1:{server.getsockname()[1]}", timeout=5.0)

    def black_hole(address: tuple[str, int], timeout: float) -> None:
        raise TimeoutError  # what connect() gives on an address that drops packets, after ``timeout``

    monkeypatch.setattr(ray_runner.socket, "create_connection", black_hole)
    with pytest.raises(ray_runner.RayClusterUnreachable, match=r"'10\.0\.0\.1:6379' .* within 2.5 s"):
        ray_runner.check_ray_address("10.0.0.1:6379", timeout=2.5)


def test_a_ray_runner_on_an_unreachable_address_raises_at_once() -> None:
    ray = pytest.importorskip("ray")
    if ray.is_initialized():  # pragma: no cover - a Ray instance of this process is used whatever the address
        pytest.skip("Ray is initialized in this process")
    from fts_gym.training.ray_runner import RayClusterUnreachable, RayRunner

    with pytest.raises(RayClusterUnreachable, match="cannot reach a Ray cluster"):
        RayRunner(address=f"127.0.0.1:{_closed_port()}")
    assert not ray.is_initialized()


# ---------------------------------------------------------------------- one run per output folder
_HOLDER = (
    "import sys\n"
    "from fts_gym.core.locks import folder_lock\n"
    "with folder_lock(sys.argv[1]):\n"
    "    print('locked', flush=True)\n"
    "    sys.stdin.read()  # holds the lock until its stdin closes (or it is killed)\n"
)


def _hold_lock(folder) -> Any:
    """A child process holding the lock of ``folder``, returned once it holds it (its 'locked' line)."""
    import subprocess
    import sys
    from pathlib import Path

    env = dict(__import__("os").environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    child = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(folder)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert child.stdout.readline() == "locked\n"
    return child


@pytest.mark.parametrize(
    "command",
    [
        ["compare", "--pretrained", "--env", "ScalarTracking-v0", "--episodes", "2"],
        ["compare", "--env", "ScalarTracking-v0", "--algos", "ppo", "--seeds", "0", "--timesteps", "64"],
        ["robustness", "--env", "ScalarTracking-v0", "--default-sweep", "--episodes", "2", "--no-figures"],
        ["baseline", "--env", "ScalarTracking-v0", "--episodes", "2"],
    ],
)
def test_a_second_run_on_a_locked_out_folder_is_refused_naming_the_first(command, tmp_path, capsys) -> None:
    """Two compare runs on one --out could crash one of them; the second is now refused before any work."""
    from fts_gym.cli import main
    from fts_gym.core.locks import LOCK_NAME

    out = tmp_path / "out"
    holder = _hold_lock(out)
    try:
        argv = [*command, "--out", str(out)]
        if command[0] == "compare" and "--pretrained" not in command:
            argv += ["--models", str(tmp_path / "models")]
        assert main(argv) == 2
        assert [p.name for p in out.iterdir()] == [LOCK_NAME]  # nothing of the second run
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"--out {str(out)!r} is in use by another fts-gym run (pid {holder.pid})" in err
    assert not (tmp_path / "models").exists()


def test_a_lock_left_by_a_killed_run_is_taken_over(tmp_path) -> None:
    import os
    import signal

    from fts_gym.core.locks import LOCK_NAME, folder_lock

    out = tmp_path / "out"
    holder = _hold_lock(out)
    holder.send_signal(signal.SIGKILL)
    holder.wait(timeout=30)
    assert (out / LOCK_NAME).read_text() == f"{holder.pid}\n"  # left behind, with the dead holder's pid
    with folder_lock(out):
        assert (out / LOCK_NAME).read_text() == f"{os.getpid()}\n"
    assert list(out.iterdir()) == []  # the lock file is removed at the end; the folder was there before


def test_a_locked_folder_refuses_this_process_too_and_a_released_one_is_reused(tmp_path) -> None:
    from fts_gym.core.locks import FolderInUseError, folder_lock

    out = tmp_path / "a" / "b"
    with folder_lock(out, "--results"):
        with pytest.raises(
            FolderInUseError, match=r"--results '.*b' is in use by another fts-gym run \(pid \d+\)"
        ):
            with folder_lock(out, "--results"):
                pass
        (out / "kept").write_text("x")
    assert sorted(p.name for p in out.iterdir()) == ["kept"]
    with folder_lock(out):  # released: the next run takes it
        pass
    with pytest.raises(ValueError, match="cannot be used as a folder: it is not a directory"):
        with folder_lock(out / "kept"):
            pass


def test_train_refuses_a_run_directory_another_training_holds(tmp_path, capsys) -> None:
    pytest.importorskip("stable_baselines3")
    from fts_gym.cli import main

    run_dir = tmp_path / "models" / "LinearSystem-v0" / "seed_0"
    holder = _hold_lock(run_dir)
    try:
        argv = ["train", "--env", "LinearSystem-v0", "--timesteps", "64", "--out", str(tmp_path / "models")]
        assert main([*argv, "--no-progress"]) == 2
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"(pid {holder.pid})" in err and "run directory" in err


# ---------------------------------------------------------------------- gym.make(render_mode=<not a string>)
@pytest.mark.parametrize("mode", [5, 1.5, True, b"human", ["human"], {"mode": "human"}])
def test_gym_make_with_a_non_string_render_mode_is_the_envs_named_error(env_id: str, mode: object) -> None:
    """gym.make(id, render_mode=5) was an AttributeError inside gymnasium.make."""
    with pytest.raises(
        ValueError, match=r"Env: render_mode must be one of \['human', 'rgb_array'\] or None, got "
    ):
        gym.make(env_id, render_mode=mode)


def test_gym_make_still_collects_frames_for_rgb_array_list() -> None:
    env = gym.make("fts_gym/LinearSystem-v0", render_mode="rgb_array_list")  # gymnasium's RenderCollection
    assert env.render_mode == "rgb_array_list" and env.unwrapped.render_mode == "rgb_array"
    env.close()


# ---------------------------------------------------------------------- normalize without observation statistics
def test_reward_only_normalization_trains_resumes_compares_and_exports(tmp_path, capsys) -> None:
    """``normalize: dict(norm_obs=False, norm_reward=True)`` crashed at the first checkpoint (no ``obs_rms``)."""
    pytest.importorskip("stable_baselines3")
    import json

    from conftest import write_hyperparams_folder

    from fts_gym.cli import main
    from fts_gym.policies.pretrained import PretrainedPolicy
    from fts_gym.training.vecnorm import VecNormalizeStats

    entry = {
        "n_envs": 2,
        "n_timesteps": 256,
        "policy": "MlpPolicy",
        "normalize": "dict(norm_obs=False, norm_reward=True)",
        "n_steps": 32,
        "batch_size": 64,
        "n_epochs": 1,
        "policy_kwargs": "dict(net_arch=[8, 8])",
    }
    hp = write_hyperparams_folder(tmp_path / "hp", {"fts_gym/LinearSystem-v0": {"ppo": entry}})
    common = ["--env", "LinearSystem-v0", "--hyperparams", str(hp)]
    train = ["train", *common, "--out", str(tmp_path / "models"), "--no-progress", "--checkpoint-every", "64"]
    assert main([*train, "--timesteps", "128"]) == 0
    assert main([*train, "--timesteps", "256", "--resume"]) == 0  # resumes from the saved statistics
    run = tmp_path / "models" / "LinearSystem-v0" / "seed_0"
    stats = VecNormalizeStats.load(run / "vecnormalize.npz")
    assert (stats.norm_obs, stats.norm_reward) == (False, True) and stats.ret_count > 0
    assert len(list((run / "checkpoints").iterdir())) >= 2

    compare = ["compare", *common, "--algos", "ppo", "--seeds", "0", "--episodes", "2"]
    assert main([*compare, "--models", str(tmp_path / "cmodels"), "--out", str(tmp_path / "results")]) == 0
    printed = capsys.readouterr().out.splitlines()
    # The summary: the reference rows, then the learner's.
    start = printed.index("fts_gym/LinearSystem-v0") + 1
    assert [line.split()[0] for line in printed[start : start + 5]] == [
        "expert",
        "expert_tuned",
        "exponential",
        "oracle",
        "PPO",
    ]
    export = ["export", *common, "--algos", "ppo", "--seeds", "0", "--models", str(tmp_path / "cmodels")]
    assert main([*export, "--out", str(tmp_path / "policies")]) == 0
    spec = tmp_path / "policies" / "LinearSystem-v0" / "ppo_seed0.json"
    assert json.loads(spec.read_text())["observation"]["normalize"] is None  # raw observations
    policy = PretrainedPolicy.load(spec)
    action = policy.predict(np.array([0.3, -0.2]), deterministic=True)[0]
    assert action.shape == (2,) and np.all(np.isfinite(action))


# ---------------------------------------------------------------------- found by the fuzz (tests/test_envs_fuzz.py)
def test_a_ragged_reset_mask_is_the_vector_envs_named_error(env_id: str) -> None:
    """A ragged nested list as reset_mask gave numpy's 'inhomogeneous shape' ValueError, naming nothing."""
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(
        ValueError, match=r"reset_mask must be a bool array of shape \(2,\), got \[\[0.0\], \[0.0, 0.0\]\]"
    ):
        envs.reset(seed=0, options={"reset_mask": [[0.0], [0.0, 0.0]]})
    envs.close()


@pytest.mark.parametrize("name", ["dt", "goal_tolerance"])
def test_a_positive_parameter_below_1e_30_is_refused(env_id: str, name: str) -> None:
    """dt = 2.2e-311 (a subnormal) made 1 / dt infinite: an OverflowError computing the frame rate."""
    with pytest.raises(ValueError, match=rf"{name} must be at least 1e-30, got 2.225073858507e-311"):
        gym.make(env_id, **{name: 2.225073858507e-311})
    gym.make(env_id, **{name: 1e-30}).close()  # the floor itself is accepted
