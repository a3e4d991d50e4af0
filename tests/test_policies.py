"""Weights-only exported policies (fts_gym.policies) and the pickle-free loading of run folders."""

from __future__ import annotations

import base64
import json
import pathlib
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fts_gym.policies import PretrainedPolicy, load_shipped, shipped_policies

LINEAR = "fts_gym/LinearSystem-v0"
UNICYCLE = "fts_gym/UnicycleTracking-v0"
TINY_PPO = dict(n_envs=2, n_steps=32, batch_size=32, n_epochs=1, policy_kwargs="dict(net_arch=[16, 8])")
TINY_SAC = dict(
    n_envs=2, learning_starts=32, batch_size=32, buffer_size=500, policy_kwargs="dict(net_arch=[16, 8])"
)


def _spec(**changes: object) -> tuple[dict, dict]:
    spec = {
        "format": "fts_gym.policy/1",
        "env_id": LINEAR,
        "algo": "ppo",
        "seed": 0,
        "num_timesteps": 1,
        "network": {"layers": [{"weight": "w", "bias": "b", "activation": "tanh"}]},
        "observation": {"dim": 2, "normalize": None},
        "action": {"dim": 1, "squash": None, "low": [-1.0], "high": [1.0]},
    }
    spec.update(changes)
    return spec, {"w": np.array([[2.0, -1.0]]), "b": np.array([0.5])}


def test_forward_pass_single_and_batched_and_clipping() -> None:
    spec, weights = _spec()
    policy = PretrainedPolicy(spec, weights)
    obs = np.array([[0.1, 0.2], [3.0, -4.0]])
    expected = np.tanh(obs @ weights["w"].T + weights["b"])
    batch, state = policy.predict(obs)
    assert state is None and batch.dtype == np.float32 and batch.shape == (2, 1)
    np.testing.assert_allclose(batch, expected, rtol=1e-7)
    single, _ = policy.predict(obs[1])
    assert single.shape == (1,)
    np.testing.assert_allclose(single, expected[1], rtol=1e-7)
    spec, weights = _spec(network={"layers": [{"weight": "w", "bias": "b", "activation": None}]})
    np.testing.assert_array_equal(PretrainedPolicy(spec, weights).predict(obs)[0], [[0.5], [1.0]])  # clipped
    squashed, weights = _spec(action={"dim": 1, "squash": "tanh", "low": [-2.0], "high": [4.0]})
    out = PretrainedPolicy(squashed, weights).predict(obs)[0]
    np.testing.assert_allclose(out, -2.0 + 3.0 * (np.tanh(expected) + 1.0), rtol=1e-6)


def test_observation_normalization_is_vecnormalize_formula() -> None:
    norm = {"mean": [1.0, -1.0], "var": [4.0, 0.25], "epsilon": 1e-8, "clip": 1.5}
    spec, weights = _spec(
        observation={"dim": 2, "normalize": norm},
        network={"layers": [{"weight": "w", "bias": "b", "activation": None}]},
    )
    weights = {"w": np.eye(2), "b": np.zeros(2)}
    spec["action"] = {"dim": 2, "squash": None, "low": [-9.0, -9.0], "high": [9.0, 9.0]}
    policy = PretrainedPolicy(spec, weights)
    obs = np.array([3.0, 9.0])
    expected = np.clip((obs - norm["mean"]) / np.sqrt(np.array(norm["var"]) + 1e-8), -1.5, 1.5)
    np.testing.assert_allclose(policy.predict(obs)[0], expected, rtol=1e-7)


def test_malformed_specs_and_calls_are_refused() -> None:
    spec, weights = _spec()
    with pytest.raises(ValueError, match="format"):
        PretrainedPolicy(dict(spec, format="other"), weights)
    with pytest.raises(ValueError, match="activation"):
        PretrainedPolicy(
            dict(spec, network={"layers": [{"weight": "w", "bias": "b", "activation": "swish!"}]}), weights
        )
    with pytest.raises(ValueError, match="do not fit input width"):
        PretrainedPolicy(spec, {"w": np.ones((1, 3)), "b": np.zeros(1)})
    with pytest.raises(ValueError, match="do not hold"):
        PretrainedPolicy(spec, {"w": weights["w"]})
    policy = PretrainedPolicy(spec, weights)
    with pytest.raises(ValueError, match="observation must have shape"):
        policy.predict(np.zeros(3))
    with pytest.raises(ValueError, match="deterministic"):
        policy.predict(np.zeros(2), deterministic=False)


# ---------------------------------------------------------------------- export from real runs
sb3 = pytest.importorskip("stable_baselines3")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from fts_gym.training.train import train

    out = tmp_path_factory.mktemp("runs")
    ppo = train(UNICYCLE, timesteps=128, out=out, hyperparams=dict(TINY_PPO, normalize=True))
    sac = train(LINEAR, algo="sac", timesteps=96, out=out, hyperparams=TINY_SAC)
    lag = train(
        "fts_gym/ObstacleReaching-v0",
        algo="ppo_lagrangian",
        timesteps=128,
        out=out,
        hyperparams=dict(TINY_PPO, lagrangian_lr=0.5, lagrangian_init=0.25),
    )
    return {"ppo": ppo.run_dir, "sac": sac.run_dir, "ppo_lagrangian": lag.run_dir}


@pytest.mark.parametrize("algo", ["ppo", "sac", "ppo_lagrangian"])
def test_exported_policy_matches_sb3_deterministic_predict(
    algo: str, runs: dict[str, Path], tmp_path: Path
) -> None:
    from fts_gym.training.export import export_run
    from fts_gym.training.predictor import load_predictor

    path = export_run(runs[algo], tmp_path)
    assert path.name == f"{algo}_seed0.json" and (tmp_path / f"{algo}_seed0.npz").is_file()
    spec = json.loads(path.read_text())
    assert spec["algo"] == algo and spec["action"]["squash"] == ("tanh" if algo == "sac" else None)
    assert [layer["activation"] for layer in spec["network"]["layers"]] == (
        ["relu", "relu", None] if algo == "sac" else ["tanh", "tanh", None]
    )
    assert (spec["observation"]["normalize"] is not None) == (runs[algo] / "vecnormalize.npz").is_file()
    assert (spec["observation"]["normalize"] is not None) == (algo != "sac")  # SAC's tiny run is unnormalized
    with np.load(tmp_path / f"{algo}_seed0.npz", allow_pickle=False) as data:
        assert all(data[k].dtype == np.float32 for k in data.files)  # exactly the trained weights
    policy = PretrainedPolicy.load(path)
    reference = load_predictor(runs[algo])
    gen = np.random.default_rng(1)
    obs = gen.normal(scale=3.0, size=(500, policy.obs_dim))
    ours, theirs = policy.predict(obs)[0], reference.predict(obs)[0]
    assert ours.shape == theirs.shape == (500, policy.action_dim)
    np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=2e-6)  # float64 here, float32 in torch
    assert 0.05 < np.mean(np.abs(theirs) < 1.0)  # not all saturated: the comparison sees the network
    np.testing.assert_allclose(policy.predict(obs[0])[0], reference.predict(obs[0])[0], rtol=1e-5, atol=2e-6)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_exported_policy_gives_the_same_episodes(algo: str, runs: dict[str, Path], tmp_path: Path) -> None:
    from fts_gym.evaluation import evaluate
    from fts_gym.evaluation.environments import make_env
    from fts_gym.training.export import export_run
    from fts_gym.training.predictor import load_predictor

    policy = PretrainedPolicy.load(export_run(runs[algo], tmp_path))
    env = make_env(policy.env_id)
    try:
        ours = evaluate(policy, env, 3, seed=77)
        theirs = evaluate(load_predictor(runs[algo]), env, 3, seed=77)
    finally:
        env.close()
    for a, b in zip(ours, theirs):
        assert a.initial_state == b.initial_state and a.success == b.success and a.steps == b.steps
        assert a.cost == b.cost
        np.testing.assert_equal(a.time_to_goal, b.time_to_goal)  # equal, or both never settled (nan)
        np.testing.assert_allclose(a.episode_return, b.episode_return, rtol=1e-4)
        np.testing.assert_allclose(a.final_error, b.final_error, rtol=1e-3, atol=1e-6)


def test_tampered_weights_are_refused(runs: dict[str, Path], tmp_path: Path) -> None:
    from fts_gym.training.export import export_run

    path = export_run(runs["ppo"], tmp_path)
    npz = tmp_path / "ppo_seed0.npz"
    npz.write_bytes(npz.read_bytes() + b"\0")
    with pytest.raises(ValueError, match="weights_sha256"):
        PretrainedPolicy.load(path)


# ---------------------------------------------------------------------- no pickle from a run folder
class _Payload:
    """Unpickling this touches a marker file: it stands for any code a pickle can run."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple:
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def _tamper(model_zip: Path, out: Path, key: str, marker: Path) -> Path:
    with zipfile.ZipFile(model_zip) as src:
        files = {name: src.read(name) for name in src.namelist()}
    data = json.loads(files["data"])
    evil = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    data[key] = {":type:": "<class 'object'>", ":serialized:": evil}
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(out, "w") as dst:
        for name, content in files.items():
            dst.writestr(name, content)
    return out


def test_a_malicious_serialized_entry_is_never_unpickled(runs: dict[str, Path], tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    from fts_gym.evaluation.environments import make_env
    from fts_gym.training.hyperparams import interpret
    from fts_gym.training.safe_load import load_model, serialized_keys, zip_data

    run = runs["ppo"]
    hp = interpret(json.loads((run / "config.json").read_text())["hyperparams"], algo="ppo")
    env = make_env(UNICYCLE)
    spaces = env.observation_space, env.action_space
    env.close()
    assert {"policy_class", "observation_space", "clip_range"} <= set(
        serialized_keys(zip_data(run / "model.zip"))
    )
    marker = tmp_path / "pwned"
    # A known entry (clip_range) carrying the payload: replaced by the hyperparameters' value, never run.
    evil = _tamper(run / "model.zip", tmp_path / "evil.zip", "clip_range", marker)
    model = load_model(evil, "ppo", hp, *spaces)
    assert not marker.exists() and model.clip_range(1.0) == hp.algo_kwargs["clip_range"]
    # An unknown serialized entry: refused before SB3 sees the file.
    odd = _tamper(run / "model.zip", tmp_path / "odd.zip", "surprise", marker)
    with pytest.raises(ValueError, match="'surprise' has no trusted replacement"):
        load_model(odd, "ppo", hp, *spaces)
    assert not marker.exists()
    # The check can fail: a plain SB3 load runs the payload.
    try:
        PPO.load(evil, device="cpu")
    except Exception:  # noqa: BLE001 - whatever the payload returned is no schedule; it has run already
        pass
    assert marker.exists()


def test_sb3_loads_parameters_weights_only() -> None:
    import inspect

    from stable_baselines3.common import save_util

    source = inspect.getsource(save_util.load_from_zip_file)
    assert "weights_only=True" in source


def test_a_space_that_differs_from_the_env_is_refused(runs: dict[str, Path]) -> None:
    from fts_gym.evaluation.environments import make_env
    from fts_gym.training.hyperparams import interpret
    from fts_gym.training.safe_load import load_model

    run = runs["ppo"]
    hp = interpret(json.loads((run / "config.json").read_text())["hyperparams"], algo="ppo")
    env = make_env(LINEAR)  # 2-dimensional observations, the unicycle run has 4
    try:
        with pytest.raises(ValueError, match="observation_space has shape"):
            load_model(run / "model.zip", "ppo", hp, env.observation_space, env.action_space)
    finally:
        env.close()


# ---------------------------------------------------------------------- the shipped policies
def test_shipped_policies_load_without_torch() -> None:
    code = (
        "import sys; from fts_gym.policies import load_shipped, shipped_policies; import fts_gym; "
        "ps = [p for e in fts_gym.ENV_IDS for p in load_shipped(e)]; "
        "print(len(ps), len(shipped_policies()), 'torch' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out[2] == "False" and out[0] == out[1]
    for path in shipped_policies():
        policy = PretrainedPolicy.load(path)
        assert path.parent.name == policy.env_id.split("/")[-1]
        assert path.stem == f"{policy.learner}_seed{policy.train_seed}"
    assert all(p.env_id == LINEAR for p in load_shipped(LINEAR))


# ---------------------------------------------------------------------- evaluation learning curve
def test_checkpoint_success_curve_evaluates_every_checkpoint_deterministically(runs: dict[str, Path]) -> None:
    from fts_gym.evaluation import evaluate
    from fts_gym.evaluation.environments import EVAL_SEED
    from fts_gym.training.checkpoint_eval import CURVE_EVAL_SEED, checkpoint_success_curve
    from fts_gym.training.predictor import load_predictor
    from fts_gym.training.rundir import list_checkpoints

    assert CURVE_EVAL_SEED > EVAL_SEED + 10**6  # disjoint from the comparison's episodes
    curve = checkpoint_success_curve(runs["ppo"], episodes=3)
    steps = [c.num_timesteps for c in list_checkpoints(runs["ppo"])]
    assert len(steps) >= 2 and [row["num_timesteps"] for row in curve] == steps
    assert all(row["episodes"] == 3 and row["eval_seed"] == CURVE_EVAL_SEED for row in curve)
    final = evaluate(
        load_predictor(runs["ppo"]), UNICYCLE, 3, seed=CURVE_EVAL_SEED
    )  # last checkpoint = final model
    assert curve[-1]["success_rate"] == np.mean([ep.success for ep in final])
    with pytest.raises(ValueError, match="episodes must be an integer"):
        checkpoint_success_curve(runs["ppo"], episodes=0)


def test_ppo_lagrangian_multiplier_is_rebuilt_from_its_json_history(runs: dict[str, Path]) -> None:
    from fts_gym.training.safe_load import load_run_model, serialized_keys, zip_data

    run = runs["ppo_lagrangian"]
    assert "multiplier" in serialized_keys(zip_data(run / "model.zip"))
    model = load_run_model(run)
    history = zip_data(run / "model.zip")["multiplier_history"]
    assert len(history) == 2 and model.multiplier.value == history[-1]["multiplier"]
    assert (model.multiplier.budget, model.multiplier.lr) == (0.0, 0.5)


# ---------------------------------------------------------------------- which checkpoint is evaluated
def _curve(successes: dict[int, float]) -> list[dict]:
    return [
        {"num_timesteps": steps, "success_rate": rate, "episodes": 20, "eval_seed": 0}
        for steps, rate in successes.items()
    ]


def test_select_checkpoint_takes_the_latest_of_the_best() -> None:
    from fts_gym.training.checkpoint_eval import select_checkpoint

    assert select_checkpoint(_curve({10: 0.0, 20: 1.0, 30: 0.95, 40: 1.0, 50: 0.0})) == 40
    assert select_checkpoint(_curve({50: 1.0, 10: 1.0, 30: 0.2})) == 50  # order of the rows does not matter
    assert (
        select_checkpoint(_curve({10: 0.3, 20: 0.1})) == 10
    )  # the best, even if nothing succeeds everywhere
    assert select_checkpoint(_curve({10: 0.0, 20: 0.0})) == 20  # all tied: the final one
    assert select_checkpoint(_curve({10: 1.0, 20: 0.0}), "final") is None
    assert select_checkpoint([]) is None
    with pytest.raises(ValueError, match="'best'"):
        select_checkpoint([], "best")


def _steps(run: Path) -> list[int]:
    from fts_gym.training.rundir import list_checkpoints

    steps = [c.num_timesteps for c in list_checkpoints(run)]
    assert len(steps) >= 2
    return steps


def test_selected_checkpoint_is_the_final_model_unless_an_earlier_one_is_better(
    runs: dict[str, Path],
) -> None:
    from fts_gym.training.checkpoint_eval import selected_checkpoint

    run = runs["ppo"]
    first, *_, last = _steps(run)
    earlier = selected_checkpoint(run, _curve({first: 1.0, last: 0.5}))
    assert earlier.num_timesteps == first and earlier.path.parent.name == "checkpoints"
    assert selected_checkpoint(run, _curve({first: 1.0, last: 1.0})).path == run  # tie: the final model
    assert selected_checkpoint(run, _curve({first: 1.0, last: 0.5}), "final").path == run
    with pytest.raises(ValueError, match="checkpoint at 7 steps"):
        selected_checkpoint(run, _curve({7: 1.0, last: 0.0}))


def _prefer_first_checkpoint(monkeypatch: pytest.MonkeyPatch, run: Path) -> int:
    """Make the validation curve of ``run`` favour its first checkpoint (the real one is 0% everywhere at 128 steps)."""
    from fts_gym.training import checkpoint_eval, compare_jobs

    first, *_, last = _steps(run)
    for module in (checkpoint_eval, compare_jobs):  # each module that calls it by name
        monkeypatch.setattr(
            module, "checkpoint_success_curve", lambda run_dir, *a, **k: _curve({first: 1.0, last: 0.0})
        )
    return first


@pytest.mark.parametrize("algo", ["ppo", "sac"])  # SAC's checkpoints also hold a replay buffer
def test_export_writes_the_selected_checkpoint_with_its_own_statistics(
    algo: str, runs: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fts_gym.training.export import export_run
    from fts_gym.training.predictor import checkpoint_predictor, load_predictor
    from fts_gym.training.rundir import list_checkpoints

    run = runs[algo]
    first = _prefer_first_checkpoint(monkeypatch, run)
    spec_path = export_run(run, tmp_path / "selected")
    spec = json.loads(spec_path.read_text())
    final = json.loads(export_run(run, tmp_path / "final", checkpoint="final").read_text())
    assert spec["num_timesteps"] == first < spec["trained_timesteps"] == final["num_timesteps"]
    assert (
        spec["checkpoint"]["selection"] == "validation"
        and spec["checkpoint"]["final_validation_success"] == 0.0
    )
    assert final["checkpoint"] == {"selection": "final", "eval_curve": [], "final_validation_success": None}
    assert spec["source"]["run"].endswith(f"checkpoints/step_{first:010d}")
    if algo == "ppo":  # normalized: the checkpoint's own running statistics
        assert spec["observation"] != final["observation"]
    checkpoint = next(c for c in list_checkpoints(run) if c.num_timesteps == first)
    policy = PretrainedPolicy.load(spec_path)
    obs = np.random.default_rng(3).normal(scale=3.0, size=(200, policy.obs_dim))
    assert policy.num_timesteps == first and policy.trained_timesteps == spec["trained_timesteps"]
    np.testing.assert_allclose(
        policy.predict(obs)[0], checkpoint_predictor(run, checkpoint).predict(obs)[0], rtol=1e-5, atol=2e-6
    )
    assert not np.allclose(policy.predict(obs)[0], load_predictor(run).predict(obs)[0])
    with pytest.raises(ValueError, match="'newest'"):
        export_run(run, tmp_path / "bad", checkpoint="newest")


def test_compare_job_evaluates_the_selected_checkpoint(
    runs: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from fts_gym.benchmark.comparison_tables import _checkpoint_cell
    from fts_gym.evaluation import evaluate
    from fts_gym.training.compare_jobs import train_and_evaluate_job
    from fts_gym.training.predictor import checkpoint_predictor
    from fts_gym.training.rundir import final_model, list_checkpoints

    run = runs["ppo"]
    first = _prefer_first_checkpoint(monkeypatch, run)
    total = final_model(run).num_timesteps
    spec = dict(
        env_id=UNICYCLE, seed=0, total=total, models_out=str(run.parent.parent), algo="ppo", safety_filter=False,
        episodes=2, eval_seed=55, hyperparams_path=None,
    )  # fmt: skip
    selected = train_and_evaluate_job(dict(spec, checkpoint="validation"))
    final = train_and_evaluate_job(dict(spec, checkpoint="final"))
    assert selected.reused and selected.train_timesteps == final.train_timesteps == total
    assert (selected.evaluated_timesteps, final.evaluated_timesteps) == (first, total)
    checkpoint = next(c for c in list_checkpoints(run) if c.num_timesteps == first)
    expected = evaluate(checkpoint_predictor(run, checkpoint), UNICYCLE, 2, seed=55)
    assert [ep.final_error for ep in selected.episodes] == [ep.final_error for ep in expected]
    assert [ep.final_error for ep in selected.episodes] != [ep.final_error for ep in final.episodes]
    assert _checkpoint_cell(final) == f"{total} (final)"
    assert _checkpoint_cell(selected) == f"{first} (best on validation; final model: 0% on validation)"


def test_checkpoint_success_curve_ends_with_the_final_model(runs: dict[str, Path], tmp_path: Path) -> None:
    import shutil

    from fts_gym.training.checkpoint_eval import checkpoint_success_curve, selected_checkpoint
    from fts_gym.training.rundir import final_model, list_checkpoints

    run = tmp_path / "run"
    shutil.copytree(runs["ppo"], run)
    *_, last = list_checkpoints(run)
    final = final_model(run).num_timesteps
    assert last.num_timesteps == final
    last.model_path.write_bytes(b"damaged")  # the final model's copy no longer verifies
    assert list_checkpoints(run)[-1].num_timesteps < final
    curve = checkpoint_success_curve(run, episodes=2)
    assert curve[-1]["num_timesteps"] == final  # evaluated from the final model itself
    past = [*curve, {"num_timesteps": final + 64, "success_rate": 1.0}]  # a resume past the final model
    assert selected_checkpoint(run, past).path == run
