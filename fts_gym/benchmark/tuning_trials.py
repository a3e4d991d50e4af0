"""Choosing among the trials of a tuning study: feasibility, ranking, validation (:mod:`fts_gym.benchmark.tuning`'s selection).

A trial is feasible when its ``violations`` user attribute (unsettled, unsafe or
colliding episodes) is 0; feasible trials are ranked by median time to goal, then
mean, then trial number; :func:`select_validated_trial` takes the first that also
passes the validation episodes. No Optuna import at module level.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

#: Fastest feasible trials re-evaluated on the validation seeds, in order, before giving up.
VALIDATION_CANDIDATES = 20


def trial_constraints(trial: Any) -> tuple[float]:
    """Optuna constraint: the number of violating episodes (feasible iff <= 0)."""
    return (float(trial.user_attrs.get("violations", 1.0)),)


def is_feasible(trial: Any) -> bool:
    return trial.value is not None and trial.user_attrs.get("violations", 1.0) <= 0.0


def ranked_feasible_trials(study: Any) -> list[Any]:
    """The finished feasible trials, fastest first: by median, then mean, then trial number."""
    import optuna

    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    feasible = [t for t in done if is_feasible(t)]
    return sorted(
        feasible, key=lambda t: (t.value, t.user_attrs.get("score", {}).get("mean", math.inf), t.number)
    )


def best_feasible_trial(study: Any) -> Any:
    """The first of :func:`ranked_feasible_trials`.

    Raises
    ------
    ValueError
        When no finished trial is feasible.
    """
    ranked = ranked_feasible_trials(study)
    if not ranked:
        raise ValueError(f"study {study.study_name!r}: none of its {len(study.trials)} trials is feasible")
    return ranked[0]


def select_validated_trial(
    study: Any, validate: Callable[[Any], dict[str, float]], key: str, candidates: int = VALIDATION_CANDIDATES
) -> tuple[Any, dict[str, float], list[int]]:
    """The fastest feasible trial that is also feasible on the validation episodes.

    Parameters
    ----------
    study : optuna.Study
    validate : callable
        ``trial -> score`` (:func:`score_episodes` of the trial's gains on the validation seeds).
    key : str
        Names the validation set; scores are cached in the study's ``validation`` attribute
        under ``"<trial number>@<key>"`` so a rerun does not evaluate them again.
    candidates : int
        How many of :func:`ranked_feasible_trials` to try, in order.

    Returns
    -------
    trial, score, rejected
        The chosen trial, its validation score and the numbers of the faster trials that failed validation.

    Raises
    ------
    ValueError
        When none of the first ``candidates`` feasible trials passes.
    """
    cache = dict(study.user_attrs.get("validation", {}))
    rejected: list[int] = []
    for trial in ranked_feasible_trials(study)[:candidates]:
        name = f"{trial.number}@{key}"
        if name not in cache:
            cache[name] = validate(trial)
            study.set_user_attr("validation", cache)
        if cache[name]["violations"] <= 0.0:
            return trial, cache[name], rejected
        rejected.append(trial.number)
    raise ValueError(
        f"study {study.study_name!r}: none of its {candidates} fastest feasible trials settles safely "
        f"in every validation episode ({key}); rejected trials {rejected}"
    )
