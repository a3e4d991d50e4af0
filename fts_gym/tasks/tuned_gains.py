"""The committed tuned gains (``fts_gym/data/tuned_gains.json``): reading, validating, writing, checking.

No Optuna here: :mod:`fts_gym.benchmark.tuning` produces the records (and compares a tuned
expert with the paper's gains), this module reads them as data (JSON, validated field by field;
never executed) and writes them.

File layout: a JSON object keyed by env id; each record holds

``gains``
    ``make_expert`` keyword arguments (``k`` a list for NIntegrator, ``K1`` nested lists).
``best_median_time_to_goal``, ``best_mean_time_to_goal``
    The study's best feasible trial on the tuning seeds (seconds).
``n_trials``, ``n_feasible``, ``best_trial``
    Finished trials of the study, how many were feasible, and the best one's number.
``seeds``
    ``{"tuning_seed": s, "n_episodes": e, "n_validation": v}``: trials ran episodes reset with
    ``s .. s + e - 1``, the chosen gains were validated on ``s + e .. s + e + v - 1``.
``validation``, ``rejected_trials``
    The chosen gains' score on the validation episodes, and the faster trials that failed them.
``sampler_seed``, ``env_kwargs``, ``fts_gym_version``, ``optuna_version``, ``command``
    What reproduces the record.
``comparison``
    :func:`compare_gains` on the comparison seeds (paper versus tuned), when it was run.
``exponential``
    Optional: a record of the same layout for the exponential baseline of that env
    (the law with ``alpha = 1``, :mod:`fts_gym.controllers.exponential`), written by
    ``fts-gym tune-expert --env ENV --law exponential``; its ``gains`` are
    ``make_expert(env, law="exponential")`` keywords and its ``comparison`` holds the
    exponential law at the paper's gains without ``alpha`` (``"paper"``) against the tuned ones.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.data import data_path
from fts_gym.core.io import atomic_write_json
from fts_gym.envs.registry import LAWS, get_task, tasks

#: Default location of the committed tuned gains (package data, so a wheel install reads them too).
TUNED_GAINS_PATH = data_path("tuned_gains.json")
#: Keys every record must have.
RECORD_KEYS = ("gains", "best_median_time_to_goal", "n_trials", "seeds", "fts_gym_version", "command")


def _env_id_of(env: str) -> str:
    """Accept a registered id, its short name or its env class name (``"NIntegratorEnv"``)."""
    for record in tasks():
        if env == record.env_class.__name__:
            return record.id
    return get_task(env).id


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _validated_gains(env_id: str, gains: Any, where: str, law: str = "finite_time") -> dict[str, Any]:
    if not isinstance(gains, dict) or not gains:
        raise ValueError(f"{where}: gains must be a non-empty JSON object, got {gains!r}")
    allowed = get_task(env_id).law(law).gain_names
    out: dict[str, Any] = {}
    for name, value in gains.items():
        if name not in allowed:
            raise ValueError(f"{where}: unknown gain {name!r} for {env_id}; allowed: {list(allowed)}")
        arr = np.asarray(value, dtype=object)
        flat = arr.reshape(-1).tolist()
        if arr.ndim > 2 or not flat:
            raise ValueError(f"{where}: gain {name!r} must be a number or a list of numbers, got {value!r}")
        for v in flat:
            _number(f"{where}: gain {name!r}", v)
        out[name] = value
    return out


def validate_record(
    env_id: str, record: Any, where: str = "tuned_gains", law: str = "finite_time"
) -> dict[str, Any]:
    """Check one record's keys and types (not its gain ranges: the expert validates those when built).

    ``law="exponential"`` checks an ``exponential`` sub-record (its gains are those of
    ``make_expert(env, law="exponential")``); a finite-time record's own ``exponential``
    sub-record, when present, is checked too.

    Raises
    ------
    ValueError
        Naming the record and the offending field.
    """
    where = f"{where}[{env_id!r}]" + ("[exponential]" if law == "exponential" else "")
    if not isinstance(record, dict):
        raise ValueError(f"{where} must be a JSON object, got {record!r}")
    missing = [k for k in RECORD_KEYS if k not in record]
    if missing:
        raise ValueError(f"{where} misses {missing}")
    _validated_gains(env_id, record["gains"], where, law)
    _number(f"{where}.best_median_time_to_goal", record["best_median_time_to_goal"])
    n = record["n_trials"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"{where}.n_trials must be an integer >= 1, got {n!r}")
    seeds = record["seeds"]
    if not (isinstance(seeds, dict) and {"tuning_seed", "n_episodes"} <= set(seeds)):
        raise ValueError(f"{where}.seeds must hold tuning_seed and n_episodes, got {seeds!r}")
    for key in ("tuning_seed", "n_episodes"):
        if isinstance(seeds[key], bool) or not isinstance(seeds[key], int) or seeds[key] < 0:
            raise ValueError(f"{where}.seeds.{key} must be an integer >= 0, got {seeds[key]!r}")
    for key in ("fts_gym_version", "command"):
        if not isinstance(record[key], str):
            raise ValueError(f"{where}.{key} must be a string, got {record[key]!r}")
    if law == "finite_time" and "exponential" in record:
        validate_record(env_id, record["exponential"], where.rsplit("[", 1)[0], "exponential")
    return record


def read_tuned_gains(path: str | os.PathLike[str] | None = None) -> dict[str, dict[str, Any]]:
    """All records of ``path`` (default :data:`TUNED_GAINS_PATH`), validated."""
    path = Path(TUNED_GAINS_PATH if path is None else path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"no tuned gains at {path}; run `fts-gym tune-expert --env ENV`") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a JSON object keyed by env id, got {type(data).__name__}")
    registered = [record.id for record in tasks()]
    unknown = sorted(set(data) - set(registered))
    if unknown:
        raise ValueError(f"{path}: keys must be env ids {sorted(registered)}, got {unknown}")
    return {k: validate_record(k, v, str(path)) for k, v in data.items()}


def load_tuned_gains(
    env: str, path: str | os.PathLike[str] | None = None, law: str = "finite_time"
) -> dict[str, Any]:
    """The tuned gains of ``env``, as keyword arguments for :func:`fts_gym.make_expert`.

    Parameters
    ----------
    env : str
        A registered id (``"fts_gym/NIntegrator-v0"``) or its env class name (``"NIntegratorEnv"``).
    path : path-like, optional
        Default :data:`TUNED_GAINS_PATH` (``fts_gym/data/tuned_gains.json``, package data).
    law : {"finite_time", "exponential"}
        The finite-time expert's gains, or its exponential baseline's (the record's
        ``exponential`` entry; keywords for ``make_expert(env, law="exponential")``).

    Returns
    -------
    dict
        For example ``{"k1": ..., "alpha": ..., "epsilon": ...}``. They were tuned for the env's
        default constructor arguments (the record's ``env_kwargs``).

    Raises
    ------
    ValueError
        Unknown env, a malformed file, or no record for ``env``.
    FileNotFoundError
        No file at ``path``.

    Examples
    --------
    >>> import fts_gym
    >>> from fts_gym.tasks.tuned_gains import load_tuned_gains
    >>> expert = fts_gym.make_expert("fts_gym/LinearSystem-v0", **load_tuned_gains("fts_gym/LinearSystem-v0"))
    """
    env_id = _env_id_of(env)
    record = tuned_record(env_id, path, law)
    if record is None:
        what = "tuned gains" if law == "finite_time" else f"tuned {law} gains"
        raise ValueError(f"env: no {what} for {env_id!r} in {path or TUNED_GAINS_PATH}")
    return dict(record["gains"])


def tuned_record(
    env_id: str, path: str | os.PathLike[str] | None = None, law: str = "finite_time"
) -> dict[str, Any] | None:
    """The validated record of ``env_id`` for ``law`` (``"finite_time"`` or ``"exponential"``), or ``None``."""
    if law not in LAWS:
        raise ValueError(f"law must be one of {list(LAWS)}, got {law!r}")
    record = read_tuned_gains(path).get(_env_id_of(env_id))
    if record is not None and law == "exponential":
        record = record.get("exponential")
    return record


def write_tuned_record(
    env_id: str, record: Mapping[str, Any], path: str | os.PathLike[str], law: str = "finite_time"
) -> Path:
    """Validate ``record`` and store it under ``env_id`` in ``path``, keeping the other records.

    ``law="exponential"`` stores it as the ``exponential`` entry of the env's finite-time
    record (which must exist: tune the finite-time expert first); a finite-time record
    keeps the ``exponential`` entry it had.
    """
    env_id = _env_id_of(env_id)
    record = validate_record(env_id, json.loads(json.dumps(dict(record))), law=law)
    target = Path(path)
    data: dict[str, Any] = dict(read_tuned_gains(target)) if target.exists() else {}
    if law == "exponential":
        if env_id not in data:
            raise ValueError(
                f"env: {target} has no finite-time record for {env_id!r} to store the exponential one beside; "
                f"run `fts-gym tune-expert --env {env_id}` first"
            )
        data[env_id] = {**data[env_id], "exponential": record}
    else:
        kept = data.get(env_id, {}).get("exponential")
        data[env_id] = dict(record) if kept is None else {**record, "exponential": kept}
    return atomic_write_json(target, data)
