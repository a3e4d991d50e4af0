"""Export finished training runs as weights-only policies (:mod:`fts_gym.policies`): ``fts-gym export``.

:func:`export_run` loads the checkpoint of a run that ``fts-gym compare`` evaluates
(:func:`fts_gym.training.checkpoint_eval.select_checkpoint`) safely
(:func:`fts_gym.training.safe_load.load_run_model`, nothing unpickled), reads
its deterministic actor (PPO and PPO-Lagrangian: the Gaussian mean network
``mlp_extractor.policy_net`` then ``action_net``; SAC: ``actor.latent_pi`` then
``actor.mu``, squashed by tanh) and its frozen observation statistics, and
writes ``<learner>_seed<k>.json`` + ``.npz`` (the format of
:mod:`fts_gym.policies.pretrained`). :func:`export_models` exports every run of a
models folder that the default ``fts-gym compare`` would use (the budget and
hyperparameters of the committed hyperparameter files) into
``fts_gym/data/policies/<EnvName>/``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym._version import __version__
from fts_gym.core.io import atomic_write_bytes, atomic_write_json
from fts_gym.core.text import short_name
from fts_gym.envs.registry import task_ids
from fts_gym.evaluation.comparison import final_validation_success
from fts_gym.policies import policies_dir
from fts_gym.policies.pretrained import FORMAT, PretrainedPolicy
from fts_gym.training.algorithms import Learner, parse_learner
from fts_gym.training.checkpoint_eval import evaluated_checkpoint, learner_selection
from fts_gym.training.hyperparams import hyperparams_digest, interpret, raw_hyperparams
from fts_gym.training.rundir import final_model, models_dir_for, round_to_rollouts, run_dir_for
from fts_gym.training.safe_load import load_run_model, run_config
from fts_gym.training.vecnorm import VecNormalizeStats


def _activation_name(module: Any) -> str:
    from torch import nn

    simple = {nn.Tanh: "tanh", nn.ReLU: "relu", nn.SiLU: "silu"}
    if type(module) in simple:
        return simple[type(module)]
    if type(module) is nn.ELU and module.alpha == 1.0:
        return "elu"
    if type(module) is nn.LeakyReLU and module.negative_slope == 0.01:
        return "leaky_relu"
    if type(module) is nn.GELU and module.approximate == "none":
        return "gelu"
    raise ValueError(f"activation {module!r} has no NumPy counterpart in fts_gym.policies.ACTIVATIONS")


def _sequential_layers(modules: Sequence[Any]) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    """Affine layers (weight, bias: the arrays as trained, float32, stored exactly) with the activation after each."""
    from torch import nn

    layers: list[dict[str, Any]] = []
    arrays: dict[str, np.ndarray] = {}
    for module in modules:
        if isinstance(module, nn.Linear):
            i = len(layers)
            arrays[f"layer{i}.weight"] = module.weight.detach().cpu().numpy().copy()
            if module.bias is None:
                raise ValueError(f"layer {module!r} has no bias")
            arrays[f"layer{i}.bias"] = module.bias.detach().cpu().numpy().copy()
            layers.append({"weight": f"layer{i}.weight", "bias": f"layer{i}.bias", "activation": None})
        elif isinstance(module, nn.Identity):
            continue
        else:
            if not layers or layers[-1]["activation"] is not None:
                raise ValueError(f"activation {module!r} does not follow an affine layer")
            layers[-1]["activation"] = _activation_name(module)
    return layers, arrays


def actor_network(model: Any, algo: str) -> tuple[list[dict[str, Any]], dict[str, np.ndarray], str | None]:
    """The deterministic actor of an SB3 model: ``(layers, arrays, squash)``.

    Raises
    ------
    ValueError
        The policy uses gSDE, a non-flatten feature extractor, or another layout.
    """
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if getattr(model, "use_sde", False):
        raise ValueError("policies trained with gSDE (use_sde) cannot be exported")
    if algo == "sac":
        actor = policy.actor
        if not isinstance(actor.features_extractor, FlattenExtractor):
            raise ValueError(f"SAC actor feature extractor {actor.features_extractor!r} is not a flatten")
        layers, arrays = _sequential_layers([*actor.latent_pi, actor.mu])
        return layers, arrays, "tanh"
    if algo in ("ppo", "ppo_lagrangian", "ppo_pid_lagrangian"):
        extractor = getattr(policy, "pi_features_extractor", policy.features_extractor)
        if not isinstance(extractor, FlattenExtractor):
            raise ValueError(f"policy feature extractor {extractor!r} is not a flatten")
        if getattr(policy, "squash_output", False):
            raise ValueError("squashed Gaussian PPO policies are not supported")
        layers, arrays = _sequential_layers([*policy.mlp_extractor.policy_net, policy.action_net])
        return layers, arrays, None
    raise ValueError(
        f"algo {algo!r} cannot be exported; choose ppo, sac, ppo_lagrangian or ppo_pid_lagrangian"
    )


def _observation_block(path: Path, dim: int) -> dict[str, Any]:
    """The observation statistics in ``path`` (a ``vecnormalize.npz``) as the policy file's block."""

    if not path.is_file():
        return {"dim": dim, "normalize": None}
    stats = VecNormalizeStats.load(path)
    if not stats.norm_obs:
        return {"dim": dim, "normalize": None}
    return {
        "dim": dim,
        "normalize": {
            "mean": [float(x) for x in stats.obs_mean],
            "var": [float(x) for x in stats.obs_var],
            "epsilon": float(stats.epsilon),
            "clip": float(stats.clip_obs),
        },
    }


def _run_label(run_dir: Path) -> str:
    """The run's path from its ``<N>steps-<digest>`` folder on (the whole path if there is none)."""
    parts = run_dir.resolve().parts
    start = next((i for i, part in enumerate(parts) if part.split("steps-")[0].isdigit()), 0)
    return "/".join(parts[start:])


def policy_file_stem(learner: str, seed: int) -> str:
    """``<learner>_seed<k>``: the file name (without suffix) of an exported policy."""
    return f"{learner}_seed{seed}"


def export_run(
    run_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str], checkpoint: str = "validation"
) -> Path:
    """Export the checkpoint of ``run_dir`` that ``fts-gym compare`` evaluates as ``<learner>_seed<k>.json`` + ``.npz``.

    ``checkpoint`` is the selection of :func:`~fts_gym.training.checkpoint_eval.select_checkpoint`
    (``"validation"``: the latest checkpoint with the highest success on the evaluation
    curve's episodes, the final model when it is among the best; ``"final"``: the final
    model). The JSON records the pick: ``num_timesteps`` (the exported checkpoint's steps),
    ``trained_timesteps`` (the run's) and ``checkpoint`` (the selection, the evaluation curve
    it was made on and the final model's validation success).

    Returns
    -------
    Path
        The JSON file; :meth:`fts_gym.policies.PretrainedPolicy.load` reads it back.

    Raises
    ------
    ValueError
        ``run_dir`` holds no finished run, or its policy cannot be exported (see :func:`actor_network`).
    """
    import stable_baselines3

    path = Path(run_dir)
    done = final_model(path)
    if done is None:
        raise ValueError(f"no finished model in {str(path)!r} (state.json done with matching digests)")
    chosen, eval_curve = evaluated_checkpoint(path, checkpoint)
    config = run_config(path)
    algo = config.get("algo", "ppo")
    learner = Learner(algo, bool(config.get("safety_filter", False))).name
    model = load_run_model(path, chosen.model_path)
    layers, arrays, squash = actor_network(model, algo)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
    weights = buffer.getvalue()
    stem = policy_file_stem(learner, int(config["seed"]))
    space = model.action_space
    spec = {
        "format": FORMAT,
        "env_id": config["env_id"],
        "env_kwargs": config.get("env_kwargs") or {},
        "algo": algo,
        "learner": learner,
        "safety_filter": bool(config.get("safety_filter", False)),
        "seed": int(config["seed"]),
        "num_timesteps": int(chosen.num_timesteps),
        "trained_timesteps": int(done.num_timesteps),
        "checkpoint": {
            "selection": learner_selection(
                path, checkpoint
            ),  # the rule applied ("safe" for cost-aware learners)
            "eval_curve": eval_curve,
            "final_validation_success": final_validation_success(eval_curve),
        },
        "hyperparams": config["hyperparams"],
        "hyperparams_sha256": hyperparams_digest(config["hyperparams"]),
        "network": {"layers": layers},
        "observation": _observation_block(
            chosen.vecnormalize_path, int(np.prod(model.observation_space.shape))
        ),
        "action": {
            "dim": int(np.prod(space.shape)),
            "squash": squash,
            "low": [float(x) for x in space.low],
            "high": [float(x) for x in space.high],
        },
        "weights": f"{stem}.npz",
        "weights_sha256": hashlib.sha256(weights).hexdigest(),
        "exported_with": {"fts_gym": __version__, "stable_baselines3": stable_baselines3.__version__},
        "source": {"run": _run_label(chosen.path), "model_sha256": chosen.state["files"]["model.zip"]},
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / f"{stem}.npz", weights)
    json_path = atomic_write_json(out / f"{stem}.json", spec)
    PretrainedPolicy.load(json_path)  # what was written reads back
    return json_path


def default_run_dirs(
    models: str | os.PathLike[str],
    envs: Sequence[str] | None = None,
    algos: Sequence[str] = ("ppo",),
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    hyperparams_path: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """The finished runs under ``models`` that ``fts-gym compare`` at its default budget would reuse.

    For every env and learner, the folder keyed by the budget and hyperparameters of the
    hyperparameter files (:func:`fts_gym.training.compare_jobs.models_dir_for`); seeds
    without a finished run there are skipped.
    """

    found = []
    for env_id in envs or task_ids():
        for name in algos:
            learner = parse_learner(name)
            try:
                raw = raw_hyperparams(env_id, hyperparams_path, learner.algo)
            except ValueError:
                continue  # no entry for this env
            hp = interpret(raw, where=f"{learner.algo} hyperparameters of {env_id}", algo=learner.algo)
            folder = models_dir_for(models, env_id, raw, round_to_rollouts(hp.n_timesteps, hp.rollout_size))
            for seed in seeds:
                run_dir = run_dir_for(folder, env_id, seed, learner.name)
                if final_model(run_dir) is not None:
                    found.append(run_dir)
    return found


def export_models(
    models: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    envs: Sequence[str] | None = None,
    algos: Sequence[str] = ("ppo",),
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    hyperparams_path: str | os.PathLike[str] | None = None,
    log: Callable[[str], None] | None = None,
    checkpoint: str = "validation",
) -> list[Path]:
    """Export the runs of :func:`default_run_dirs` into ``out/<EnvName>/`` (default the package data folder).

    ``checkpoint``: which checkpoint of each run (:func:`export_run`).

    Returns
    -------
    list of Path
        The JSON files written.
    """

    say = log or (lambda message: None)
    root = Path(out) if out is not None else policies_dir()
    written = []
    for run_dir in default_run_dirs(models, envs, algos, seeds, hyperparams_path):
        config = json.loads((run_dir / "config.json").read_text(encoding="utf-8"))
        path = export_run(run_dir, root / short_name(config["env_id"]), checkpoint)
        say(f"exported {run_dir} -> {path}")
        written.append(path)
    return written
