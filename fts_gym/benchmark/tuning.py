r"""Tuned experts: the fastest admissible gains of each theorem under the env's input bounds.

:func:`tune_expert` searches the gains each expert class validates (the theorem's
admissible set) with Optuna's TPE sampler for the smallest median time to goal over
seeded episodes, keeping every episode settled and safe. The tuned gains are
committed as data (``fts_gym/data/tuned_gains.json``, package data) and read back by
:func:`load_tuned_gains`; ``make_expert(env, **load_tuned_gains(name))`` builds a tuned expert.

Search space: :mod:`fts_gym.controllers.gain_space` (the validated ranges; where open or unbounded, the finite box searched and why).

Objective and constraint
------------------------
A trial evaluates the expert on ``n_episodes`` episodes reset with seeds
``tuning_seed + i`` (:func:`fts_gym.evaluation.evaluate_expert`), default
:data:`TUNING_SEED` ``+ i``: disjoint from the comparison's ``EVAL_SEED + i``
(:data:`fts_gym.evaluation.environments.EVAL_SEED`), the baselines' ``0 + i`` and the training
env seeds (below ``2.1e6``). Its value is the median time to goal, an unsettled episode
counted as the episode length (:func:`score_episodes`). The safety constraint is an
Optuna constraint, not a penalty (``trial.set_constraint`` on Optuna >= 5,
``TPESampler(constraints_func=...)`` before): the number of
episodes that are unsettled, have a cost step (safety violation) or collide must be 0.
The feasible trials are ranked by median, ties broken by the mean and then by trial
number (:func:`ranked_feasible_trials`); infeasible trials are never chosen. With
``n_validation > 0`` (the CLI's default 200) the result is the first ranked trial that also
settles safely in every one of ``n_validation`` further episodes, seeds
``tuning_seed + n_episodes + i`` (:func:`select_validated_trial`): 40 episodes cannot see a
1 % failure rate, and the first NIntegrator optimum failed 1 of the 100 comparison episodes.
The paper's gains are enqueued as trial 0, so the result is never slower than them on
the tuning seeds when they are feasible there.

Reproducibility and resume
--------------------------
The study lives in an SQLite file (``optuna.storages.RDBStorage("sqlite:///path")``).
``n_trials`` is the total number of finished trials wanted: calling again runs only
the missing ones (and a larger ``n_trials`` extends the study). Before trial ``t`` the
sampler is a fresh ``TPESampler(seed=s_t)`` with :math:`s_t` drawn from
``SeedSequence([sampler_seed, t])``, so the trials depend only on the stored history:
an interrupted and resumed study proposes the same gains as an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym._version import __version__
from fts_gym.benchmark.tuning_trials import (
    VALIDATION_CANDIDATES,
    best_feasible_trial,
    is_feasible,
    ranked_feasible_trials,
    select_validated_trial,
    trial_constraints,
)
from fts_gym.controllers.gain_space import (
    ALPHA_MARGIN,
    GAIN_SPAN,
    GainRange,
    gains_from_params,
    params_from_gains,
)
from fts_gym.envs.registry import LAWS, task_ids
from fts_gym.evaluation import default_horizon, evaluate_expert
from fts_gym.evaluation.environments import EVAL_EPISODES as DEFAULT_EPISODES
from fts_gym.evaluation.environments import EVAL_SEED
from fts_gym.tasks.experts import make_expert, search_space
from fts_gym.tasks.tuned_gains import (
    TUNED_GAINS_PATH,
    load_tuned_gains,
    write_tuned_record,
)

#: Reset seed of tuning episode 0 (episode ``i`` uses ``TUNING_SEED + i``).
TUNING_SEED = 500_000_000


@dataclass
class TuningResult:
    """Outcome of :func:`tune_expert` (the best feasible trial of the study)."""

    env_id: str
    gains: dict[str, Any]
    best_median_time_to_goal: float
    best_mean_time_to_goal: float
    best_trial: int
    n_trials: int
    n_feasible: int
    tuning_seed: int
    n_episodes: int
    sampler_seed: int
    study_name: str
    study_path: str
    n_validation: int = 0
    validation: dict[str, float] | None = None
    rejected_trials: list[int] = field(default_factory=list)


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_tuning_seeds(tuning_seed: int, n_episodes: int) -> None:
    """Raise ValueError if ``tuning_seed + i``, ``i < n_episodes``, meets the comparison's or the baselines' seeds."""

    reserved = {"comparison": (EVAL_SEED, EVAL_SEED + DEFAULT_EPISODES), "baseline": (0, DEFAULT_EPISODES)}
    for what, (lo, hi) in reserved.items():
        if tuning_seed < hi and lo < tuning_seed + n_episodes:
            raise ValueError(
                f"tuning_seed: seeds {tuning_seed}..{tuning_seed + n_episodes - 1} overlap the {what} seeds {lo}..{hi - 1}"
            )


def _study(study_path: str | os.PathLike[str], study_name: str, settings: dict[str, Any]) -> Any:
    import optuna

    path = Path(study_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    storage = optuna.storages.RDBStorage(f"sqlite:///{path.resolve()}")
    study = optuna.create_study(
        study_name=study_name, storage=storage, direction="minimize", load_if_exists=True
    )
    stored = study.user_attrs.get("settings")
    if stored is None:
        study.set_user_attr("settings", settings)
    elif stored != settings:
        diff = {k: (stored.get(k), v) for k, v in settings.items() if stored.get(k) != v}
        raise ValueError(
            f"study_path: study {study_name!r} in {path} was run with other settings (stored, given): {diff}; "
            "use another study_path or the same settings"
        )
    return study


def tune_expert(
    env_id: str,
    n_trials: int,
    study_path: str | os.PathLike[str],
    tuning_seed: int = TUNING_SEED,
    n_episodes: int = 40,
    sampler_seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    study_name: str | None = None,
    progress: Callable[[Any], None] | None = None,
    n_validation: int = 0,
    law: str = "finite_time",
) -> TuningResult:
    """Search the admissible gains of ``env_id``'s expert for the smallest median time to goal.

    Parameters
    ----------
    env_id : str
        One of ``fts_gym.ENV_IDS``.
    n_trials : int
        Total number of finished trials wanted in the study (a resumed study runs the missing ones).
    study_path : path-like
        SQLite file holding the study (created if missing; resumed if it holds the study).
    tuning_seed : int
        Episode ``i`` of every trial is reset with ``tuning_seed + i``.
    n_episodes : int
        Episodes per trial.
    sampler_seed : int
        Seed of the TPE samplers (see the module docstring).
    env_kwargs : mapping, optional
        Constructor arguments of the env.
    study_name : str, optional
        Default ``"tune-expert:<env_id>"``.
    progress : callable, optional
        Called with each finished ``optuna.trial.FrozenTrial``.
    n_validation : int
        Validation episodes (seeds ``tuning_seed + n_episodes + i``): the result is the fastest
        feasible trial that also settles safely in all of them (:func:`select_validated_trial`);
        0 takes :func:`best_feasible_trial`.
    law : {"finite_time", "exponential"}
        The paper's expert, or its exponential baseline (``make_expert(env, law="exponential")``,
        the same law with ``alpha = 1``; :func:`fts_gym.tasks.experts.search_space` drops ``alpha``).
        Default study name ``"tune-expert:<env_id>:exponential"`` for the latter.

    Returns
    -------
    TuningResult

    Raises
    ------
    ValueError
        Bad arguments, seeds overlapping the comparison's, a stored study with other
        settings, or no feasible trial.
    """
    import optuna

    n_trials = _check_int("n_trials", n_trials, 1)
    n_episodes = _check_int("n_episodes", n_episodes, 1)
    tuning_seed = _check_int("tuning_seed", tuning_seed, 0)
    sampler_seed = _check_int("sampler_seed", sampler_seed, 0)
    n_validation = _check_int("n_validation", n_validation, 0)
    check_tuning_seeds(tuning_seed, n_episodes + n_validation)
    space = search_space(env_id, env_kwargs, law)
    horizon = default_horizon(env_id, env_kwargs)
    law_gains = {} if law == "finite_time" else {"law": law}  # make_expert keyword
    name = study_name or f"tune-expert:{env_id}" + (f":{law}" if law_gains else "")
    settings = {
        "env_id": env_id,
        "env_kwargs": dict(env_kwargs or {}),
        "tuning_seed": tuning_seed,
        "n_episodes": n_episodes,
        "sampler_seed": sampler_seed,
        "space": [r.stored() for r in space],
        **law_gains,  # absent for the finite-time law, so its stored studies still resume
    }
    settings = json.loads(json.dumps(settings))  # as stored (inf -> Infinity round trip)

    def violations(trial: Any, value: float) -> None:
        trial.set_user_attr("violations", value)
        if hasattr(trial, "set_constraint"):  # Optuna >= 5; older ones read it through constraints_func
            trial.set_constraint("violations", value)

    def objective(trial: Any) -> float:
        gains = gains_from_params(
            {r.name: trial.suggest_float(r.name, r.low, r.high, log=r.log) for r in space}, space
        )
        gains.update(law_gains)
        try:
            episodes = evaluate_expert(
                env_id, n_episodes, seed=tuning_seed, env_kwargs=env_kwargs, gains=gains
            )
        except ValueError as exc:  # GainError: a K1 sample that is not Hurwitz
            trial.set_user_attr("error", str(exc))
            violations(trial, float(n_episodes))
            return float(horizon)
        score = score_episodes(episodes, horizon)
        trial.set_user_attr("score", score)  # one attribute: each is an SQLite commit
        violations(trial, score["violations"])
        return score["median"]

    previous = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler_kwargs: dict[str, Any] = (
        {} if hasattr(optuna.trial.Trial, "set_constraint") else {"constraints_func": trial_constraints}
    )
    try:
        study = _study(study_path, name, settings)
        if not study.trials:  # trial 0: the paper's gains (make_expert's defaults)
            paper = make_expert(env_id, env_kwargs=dict(env_kwargs or {}), **law_gains).gains()
            study.enqueue_trial(params_from_gains(paper, space), user_attrs={"paper_gains": True})
        while True:
            done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            if len(done) >= n_trials:
                break
            seed = int(np.random.SeedSequence([sampler_seed, len(study.trials)]).generate_state(1)[0])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                study.sampler = optuna.samplers.TPESampler(seed=seed, **sampler_kwargs)
            study.optimize(objective, n_trials=1, catch=())
            if progress is not None:
                progress(study.trials[-1])
    finally:
        optuna.logging.set_verbosity(previous)
    validation: dict[str, float] | None = None
    rejected: list[int] = []
    if n_validation:
        first = tuning_seed + n_episodes

        def validate(trial: Any) -> dict[str, float]:
            gains = {**gains_from_params(trial.params, space), **law_gains}
            episodes = evaluate_expert(env_id, n_validation, seed=first, env_kwargs=env_kwargs, gains=gains)
            return score_episodes(episodes, horizon)

        best, validation, rejected = select_validated_trial(study, validate, f"{first}+{n_validation}")
    else:
        best = best_feasible_trial(study)
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    return TuningResult(
        env_id=env_id,
        gains=gains_from_params(best.params, space),
        best_median_time_to_goal=float(best.value),
        best_mean_time_to_goal=float(best.user_attrs["score"]["mean"]),
        best_trial=best.number,
        n_trials=len(done),
        n_feasible=sum(1 for t in done if is_feasible(t)),
        tuning_seed=tuning_seed,
        n_episodes=n_episodes,
        sampler_seed=sampler_seed,
        study_name=name,
        study_path=str(study_path),
        n_validation=n_validation,
        validation=validation,
        rejected_trials=rejected,
    )


@dataclass
class TuneExpertArgs:
    """Arguments of ``fts-gym tune-expert --env ENV`` (one option per field, ``--n-trials`` for ``n_trials``)."""

    n_trials: int = field(
        default=150,
        metadata={"help": "finished trials wanted in the study (a rerun resumes, running the missing ones)"},
    )
    n_episodes: int = field(default=40, metadata={"help": "seeded episodes per trial"})
    n_validation: int = field(
        default=200,
        metadata={"help": "further tuning-seed episodes the chosen gains must settle safely in; 0 to skip"},
    )
    tuning_seed: int = field(
        default=TUNING_SEED,
        metadata={"help": "reset seed of tuning episode 0 (disjoint from the comparison's)"},
    )
    sampler_seed: int = field(
        default=0, metadata={"help": "seed of the TPE sampler (a rerun reproduces the study)"}
    )
    study_path: str = field(
        default="runs/tune/studies.db", metadata={"help": "SQLite file holding the Optuna study"}
    )
    output: str = field(
        default="fts_gym/data/tuned_gains.json",
        metadata={"help": "JSON file the tuned gains are written into (per env id); empty to skip"},
    )
    law: str = field(
        default="finite_time",
        metadata={
            "help": "finite_time (the paper's law) or exponential (the same law with alpha = 1, stored as the "
            "env record's 'exponential' entry)"
        },
    )
    verify_episodes: int = field(
        default=100,
        metadata={
            "help": "comparison episodes (seeds EVAL_SEED + i) to compare paper and tuned gains on; 0 to skip"
        },
    )


def check_law(law: Any) -> str:
    """Return ``law`` if it is one of :data:`fts_gym.controllers.exponential.LAWS`, else raise ValueError."""

    if law not in LAWS:
        raise ValueError(f"law must be one of {list(LAWS)}, got {law!r}")
    return str(law)


def command_line(env_id: str, args: TuneExpertArgs) -> str:
    """The ``fts-gym tune-expert`` command that reproduces a run with ``args`` (``--law`` only when not finite_time)."""
    fields = {k: v for k, v in asdict(args).items() if not (k == "law" and v == "finite_time")}
    opts = " ".join(f"--{k.replace('_', '-')} {v if v != '' else repr(v)}" for k, v in fields.items())
    return f"fts-gym tune-expert --env {env_id} {opts}"


def tune_expert_main(
    env_id: str, args: TuneExpertArgs | None = None, progress: Callable[[Any], None] | None = None
) -> dict[str, Any]:
    """``fts-gym tune-expert --env ENV``: tune, compare with the paper's gains, write the record.

    Parameters
    ----------
    env_id : str
        One of ``fts_gym.ENV_IDS`` (default constructor arguments).
    args : TuneExpertArgs, optional
        Defaults as in :class:`TuneExpertArgs`.
    progress : callable, optional
        Passed to :func:`tune_expert`.

    Returns
    -------
    dict
        The record written to ``args.output`` (see :mod:`fts_gym.tasks.tuned_gains`), plus
        ``study_name``, ``study_path`` and ``output``.
    """
    import optuna

    args = TuneExpertArgs() if args is None else args
    if env_id not in task_ids():
        raise ValueError(f"env_id must be one of {list(task_ids())}, got {env_id!r}")
    verify = _check_int("verify_episodes", args.verify_episodes, 0)
    check_law(args.law)
    result = tune_expert(
        env_id,
        args.n_trials,
        args.study_path,
        tuning_seed=args.tuning_seed,
        n_episodes=args.n_episodes,
        sampler_seed=args.sampler_seed,
        progress=progress,
        n_validation=args.n_validation,
        law=args.law,
    )
    record: dict[str, Any] = {
        "gains": result.gains,
        "best_median_time_to_goal": result.best_median_time_to_goal,
        "best_mean_time_to_goal": result.best_mean_time_to_goal,
        "best_trial": result.best_trial,
        "n_trials": result.n_trials,
        "n_feasible": result.n_feasible,
        "seeds": {
            "tuning_seed": result.tuning_seed,
            "n_episodes": result.n_episodes,
            "n_validation": result.n_validation,
        },
        "validation": result.validation,
        "rejected_trials": result.rejected_trials,
        "sampler_seed": result.sampler_seed,
        "env_kwargs": {},
        "fts_gym_version": __version__,
        "optuna_version": optuna.__version__,
        "command": command_line(env_id, args),
    }
    if verify:
        record["comparison"] = {
            "seeds": {"first": EVAL_SEED, "n_episodes": verify},
            **compare_gains(env_id, result.gains, verify, EVAL_SEED, law=args.law),
        }
    if args.output:
        write_tuned_record(env_id, record, args.output, law=args.law)
    return {**record, "study_name": result.study_name, "study_path": result.study_path, "output": args.output}


__all__ = [
    "ALPHA_MARGIN",
    "GAIN_SPAN",
    "TUNED_GAINS_PATH",
    "TUNING_SEED",
    "GainRange",
    "TuneExpertArgs",
    "TuningResult",
    "VALIDATION_CANDIDATES",
    "best_feasible_trial",
    "ranked_feasible_trials",
    "select_validated_trial",
    "check_law",
    "check_tuning_seeds",
    "command_line",
    "gains_from_params",
    "load_tuned_gains",
    "params_from_gains",
    "score_episodes",
    "tune_expert",
    "tune_expert_main",
]


def score_episodes(episodes: Sequence[Any], horizon: float) -> dict[str, float]:
    """Objective and constraint of a set of episodes (one definition for tuning and verification).

    Parameters
    ----------
    episodes : sequence of EpisodeResult
    horizon : float
        Episode length in seconds; an unsettled episode counts as ``horizon``.

    Returns
    -------
    dict
        ``median`` and ``mean`` time to goal (unsettled = ``horizon``), ``unsettled``, ``unsafe``
        (episodes with a cost step or a collision), ``cost`` (total cost steps), ``collisions``,
        ``success`` (count) and ``violations = unsettled + unsafe`` (feasible iff 0).
    """
    t = np.array([e.time_to_goal for e in episodes], dtype=np.float64)
    unsettled = int(np.sum(~np.isfinite(t)))
    times = np.where(np.isfinite(t), t, horizon)
    unsafe = int(sum(1 for e in episodes if e.cost > 0 or e.collision))
    return {
        "median": float(np.median(times)),
        "mean": float(np.mean(times)),
        "unsettled": float(unsettled),
        "unsafe": float(unsafe),
        "cost": float(sum(e.cost for e in episodes)),
        "collisions": float(sum(1 for e in episodes if e.collision)),
        "success": float(sum(1 for e in episodes if e.success)),
        "violations": float(unsettled + unsafe),
    }


def compare_gains(
    env_id: str,
    gains: Mapping[str, Any],
    n_episodes: int,
    seed: int,
    env_kwargs: Mapping[str, Any] | None = None,
    law: str = "finite_time",
) -> dict[str, dict[str, float]]:
    """:func:`score_episodes` of the paper's gains and of ``gains`` on the same seeded episodes.

    Parameters
    ----------
    env_id : str
    gains : mapping
        Gains for ``make_expert`` (e.g. :func:`load_tuned_gains`).
    n_episodes, seed : int
        Episode ``i`` is reset with ``seed + i`` for both experts (paired starts).
    env_kwargs : mapping, optional
    law : {"finite_time", "exponential"}
        Which law both run (``make_expert(env, law=law)``): "paper" is its default gains.

    Returns
    -------
    dict
        ``{"paper": score, "tuned": score}``.
    """

    horizon = default_horizon(env_id, env_kwargs)
    paper = None if law == "finite_time" else {"law": law}
    return {
        "paper": score_episodes(
            evaluate_expert(env_id, n_episodes, seed=seed, env_kwargs=env_kwargs, gains=paper), horizon
        ),
        "tuned": score_episodes(
            evaluate_expert(
                env_id, n_episodes, seed=seed, env_kwargs=env_kwargs, gains={**(paper or {}), **gains}
            ),
            horizon,
        ),
    }
