r"""Robustness sweeps: the experts and the learned policies under growing perturbations.

For each perturbation ``kind`` (:data:`KINDS`) and ``level``, every policy runs
the same ``n_episodes`` episodes on the perturbed env, batched on the native
vector env (:func:`~fts_gym.evaluation.rollouts.evaluate` with ``batched=True``):
episode ``i`` is reset with ``seed + i``, so every policy starts from the same
state and sees the same perturbation draws (the per-episode parameter errors are
drawn right after the start, the random disturbance and noise every step, from
the episode's stream, independently of the actions; an episode that ends early
by collision only uses fewer of them).

Per point: the success rate, the violation rate (episodes with a safety-cost
step) with Wilson intervals, the median time to goal of the successful
episodes and the median ``residual_error`` (the neighbourhood the error is held
in over the last fifth of the episode) with percentile-bootstrap intervals
(:mod:`fts_gym.evaluation.statistics`), and where the paper's analysis gives
one, the predicted neighbourhood (:func:`predicted_neighbourhood`).

The policies: ``expert`` and ``expert_tuned`` (:func:`fts_gym.make_expert` with
``gains="paper"`` / ``"tuned"``, always on the NOMINAL model), ``ppo`` (the trained
runs of a models folder) and ``ppo_dr`` (runs trained on a perturbed env whose
perturbation belongs to the same kind: domain randomization over the family).
Policies are built by the caller (:func:`find_runs`, :func:`expert_policies`) and
passed in, so this module needs no training code.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import atomic_write_text
from fts_gym.envs.registry import task_of
from fts_gym.evaluation.rollouts import evaluate
from fts_gym.evaluation.statistics import bootstrap_ci, wilson_ci
from fts_gym.systems.perturbations import Perturbation


@dataclass(frozen=True)
class Kind:
    """A one-parameter family of perturbations: ``level -> Perturbation`` fields."""

    description: str
    fields: Callable[[float], dict[str, Any]]
    unit: str


KINDS: dict[str, Kind] = {
    "matched_constant": Kind(
        "constant disturbance d = level through the input",
        lambda v: {"disturbance": "constant", "magnitude": v},
        "input units",
    ),
    "matched_random": Kind(
        "random disturbance U([-level, level]) per input component, new every step",
        lambda v: {"disturbance": "random", "magnitude": v},
        "input units",
    ),
    "unmatched_random": Kind(
        "random disturbance U([-level, level]) per state component, on the state derivative",
        lambda v: {"disturbance": "random", "magnitude": v, "channel": "unmatched"},
        "state units/s",
    ),
    "matched_sinusoid": Kind(
        "sampled sinusoid level sin(t) through the input",
        lambda v: {"disturbance": "sinusoid", "magnitude": v, "frequency": 1.0},
        "input units",
    ),
    "noise": Kind(
        "Gaussian sensor noise of standard deviation level",
        lambda v: {"noise": "gaussian", "noise_scale": v},
        "observation units",
    ),
    "mismatch": Kind("every plant parameter times 1 + level", lambda v: {"mismatch": v}, "relative"),
    "mismatch_random": Kind(
        "every plant parameter times 1 + U(-level, level), drawn per episode",
        lambda v: {"mismatch": v, "randomize_mismatch": True},
        "relative",
    ),
    "delay": Kind("input delay of level control periods", lambda v: {"delay": int(v)}, "periods"),
}


def perturbation_for(kind: str, level: float) -> Perturbation:
    """The perturbation of ``kind`` at ``level``.

    Raises
    ------
    ValueError
        Unknown kind (the message lists them) or a level the perturbation refuses (quoted).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown perturbation kind {kind!r}; choose one of: {', '.join(KINDS)}")
    if kind == "delay" and not float(level).is_integer():
        raise ValueError(f"delay levels are whole control periods, got {level!r}")
    parsed = Perturbation.parse("robustness", KINDS[kind].fields(float(level)))
    assert parsed is not None
    return parsed


def kind_of(perturbation: Mapping[str, Any] | Perturbation | None) -> str | None:
    """The kind a (recorded) perturbation belongs to, or ``None`` (off, or a mixture of several)."""
    p = Perturbation.parse("kind_of", perturbation)
    level = None if p is None or p.is_off else _level_of(p)
    if level is None:
        return None
    for name in KINDS:
        try:
            if perturbation_for(name, level) == p:
                return name
        except ValueError:  # e.g. a fractional level of delay
            continue
    return None


def _level_of(p: Perturbation) -> float | None:
    if p.has_disturbance:
        return float(p.magnitude) if isinstance(p.magnitude, float) else None
    if p.has_noise:
        return p.noise_scale
    if p.has_mismatch:
        return p.mismatch
    return float(p.delay) if p.delay else None


# ---------------------------------------------------------------------- theory
def predicted_neighbourhood(env: Any, expert: Any, kind: str, level: float) -> float:
    r"""The error neighbourhood the paper's analysis predicts under a matched disturbance, or NaN.

    ScalarTracking (Lemma ``Sclr FT``, eq. ``scrl u``): with ``d`` through the
    input, the error obeys :math:`\dot e = -k\,\mathrm{sign}(e)|e|^\alpha + b d`, so
    :math:`V = e^2/2` decreases wherever :math:`k|e|^\alpha > |b| D`
    (:math:`|d| \le D`): the error enters, in finite time, and stays in
    :math:`|e| \le (|b| D / k)^{1/\alpha}`; a constant ``d`` holds it exactly there.

    ObstacleReaching (eqs. ``BF eq``, ``u consens``): near the goal
    :math:`\nabla B \approx 2 (x - \tau)/x_o^\tau` with :math:`x_o^\tau = \|\tau - o\| - d_c + 1/\epsilon`,
    so the law is :math:`u \approx -k_e\, e\, \|e\|^{\alpha - 1}`, :math:`k_e = k_1 (2/x_o^\tau)^\alpha`, and
    :math:`\|e\| \le (\|d\|_{\max} / k_e)^{1/\alpha}` with :math:`\|d\|_{\max} = D\sqrt n`
    (a box-bounded ``d``; ``D`` for a constant one along the diagonal, as here: every
    component equal, so :math:`\|d\| = D \sqrt n` too). The ``alpha -> 0`` limit is the gain
    condition :math:`k_e > \|d\|_{\max}` for exact rejection.

    LinearSystem (Theorem ``FTS Lin Sys``, eqs. ``u-FTS``, ``x-a``): with
    :math:`A_{cl} = A + B K_1`, the expert's :math:`P` and :math:`Q = -(A_{cl}^T P + P A_{cl})`,
    :math:`V = x^T P x` obeys :math:`\dot V \le -\|x\|\,(\lambda_{min}(Q)\|x\| +
    2\lambda_{min}(P)\|x\|^\alpha - 2\|P B\|\,\|d\|_{\max})`, negative outside the ball of the
    root :math:`r^*` of the bracket; the smallest level set of ``V`` holding that ball bounds
    the error ultimately: :math:`\|x\| \le r^* \sqrt{\lambda_{max}(P)/\lambda_{min}(P)}`
    (:math:`\|d\|_{\max} = D\sqrt m`). A Lyapunov bound, so conservative.

    All hold in continuous time and while the input does not saturate (``u_max``
    must exceed ``|-a x + \dot x_d| + k |e|^\alpha + D`` resp. the law's magnitude plus
    ``D``); sampling adds the chattering floor the env documents. For the other envs
    and kinds no bound is computed (NaN).
    """
    if kind not in ("matched_constant", "matched_random", "matched_sinusoid"):
        return math.nan
    base = getattr(env, "unwrapped", env)
    rule = task_of(base).disturbance_neighbourhood
    return math.nan if rule is None else float(rule(base, expert, level))


# ---------------------------------------------------------------------- policies
@dataclass(frozen=True)
class Run:
    """A trained run found in a models folder."""

    path: Path
    env_id: str
    seed: int
    kind: str | None  # the perturbation family it was trained on (None: the nominal env)
    perturbation: dict[str, Any] | None


def find_runs(models: Sequence[str | os.PathLike[str]], env_id: str) -> list[Run]:
    """PPO runs of ``env_id`` (no safety filter, finished or not) under the folders ``models``, sorted.

    A run is a folder holding ``config.json`` (read as JSON) and ``model.zip``;
    only runs whose ``env_kwargs`` are empty or hold only a ``perturbation`` count.
    """
    runs = []
    seen: set[Path] = set()  # a run under two of the folders (or one folder given twice) counts once
    for root in models:
        for config_path in sorted(Path(root).glob("**/config.json")):
            if "checkpoints" in config_path.parts or not (config_path.parent / "model.zip").is_file():
                continue
            if config_path.parent.resolve() in seen:
                continue
            seen.add(config_path.parent.resolve())
            try:
                config = json.loads(config_path.read_text())
            except (OSError, json.JSONDecodeError):
                continue
            kwargs = config.get("env_kwargs") or {}
            if (
                config.get("env_id") != env_id
                or config.get("algo", "ppo") != "ppo"
                or config.get("safety_filter")
                or set(kwargs) - {"perturbation"}
            ):
                continue
            perturbation = kwargs.get("perturbation")
            runs.append(
                Run(
                    config_path.parent,
                    env_id,
                    int(config.get("seed", 0)),
                    kind_of(perturbation),
                    perturbation,
                )
            )
    return runs


# ---------------------------------------------------------------------- the sweep
def point_statistics(
    episodes: Sequence[Any], n_boot: int = 1000, seed: int = 0, confidence: float = 0.95
) -> dict[str, Any]:
    """One point of a sweep: rates with Wilson intervals, medians with percentile-bootstrap intervals."""
    n = len(episodes)
    gen = np.random.default_rng(seed)
    out: dict[str, Any] = {"n": n}
    for name, flags in (
        ("success", [ep.success for ep in episodes]),
        ("violation", [ep.cost > 0 for ep in episodes]),
    ):
        k = int(np.count_nonzero(flags))
        out[f"{name}_rate"], out[f"{name}_ci"] = k / n, list(wilson_ci(k, n, confidence))
    for name, values in (
        ("time_to_goal", [ep.time_to_goal for ep in episodes if ep.success]),
        ("residual_error", [ep.residual_error for ep in episodes]),
        ("final_error", [ep.final_error for ep in episodes]),
    ):
        finite = np.array([v for v in values if math.isfinite(v)], dtype=np.float64)
        if finite.size == 0:
            out[name], out[f"{name}_ci"] = math.nan, [math.nan, math.nan]
        elif finite.size == 1 or np.all(finite == finite[0]):
            out[name], out[f"{name}_ci"] = float(finite[0]), [float(finite[0])] * 2
        else:
            out[name] = float(np.median(finite))
            out[f"{name}_ci"] = list(bootstrap_ci(finite, np.median, n_boot, confidence, gen, "percentile"))
    return out


def sweep(
    env_id: str,
    kind: str,
    levels: Sequence[float],
    policies: Mapping[str, Any],
    n_episodes: int = 100,
    seed: int = 0,
    batch_size: int | None = None,
    n_boot: int = 1000,
    theory: Callable[[str, float], float] | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Every policy at every level of ``kind``: one row per (level, policy), in that order.

    Parameters
    ----------
    env_id : str
    kind : str
        One of :data:`KINDS`.
    levels : sequence of float
    policies : mapping
        Name -> policy (a predictor accepting a batch of observations), or name ->
        ``(policy, levels)`` to run that policy only at some levels.
    n_episodes, seed, batch_size
        As in :func:`~fts_gym.evaluation.rollouts.evaluate` (batched).
    n_boot : int
        Bootstrap resamples per interval.
    theory : callable, optional
        ``(policy name, level) -> predicted neighbourhood`` (NaN where none), stored as
        ``predicted_neighbourhood`` on the policy's row.
    progress : callable, optional
        Called with a line per finished point.
    """

    perturbations = [perturbation_for(kind, level) for level in levels]  # all checked before any work
    rows = []
    for level, perturbation in zip(levels, perturbations):
        kwargs = {"perturbation": perturbation.to_dict()}
        for name, policy in policies.items():
            episodes = evaluate(policy, env_id, n_episodes, seed, kwargs, batched=True, batch_size=batch_size)
            row = {
                "env_id": env_id,
                "kind": kind,
                "level": float(level),
                "policy": name,
                **point_statistics(episodes, n_boot, seed),
                "predicted_neighbourhood": math.nan if theory is None else theory(name, float(level)),
            }
            rows.append(row)
            if progress is not None:
                progress(
                    f"{env_id} {kind}={level:g} {name}: success {row['success_rate']:.2f}, "
                    f"residual {row['residual_error']:.3g}"
                )
    return rows


#: Columns of a sweep's CSV (one row per env, kind, level and policy).
CSV_FIELDS: tuple[str, ...] = (
    "env_id",
    "kind",
    "level",
    "policy",
    "n",
    "success_rate",
    "success_ci",
    "violation_rate",
    "violation_ci",
    "time_to_goal",
    "time_to_goal_ci",
    "residual_error",
    "residual_error_ci",
    "final_error",
    "final_error_ci",
    "predicted_neighbourhood",
)


def write_sweep_csv(path: str | os.PathLike[str], rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write the rows of a sweep as CSV (intervals as ``lo;hi``), atomically."""
    import csv
    import io

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_FIELDS)
    for row in rows:
        cells = []
        for name in CSV_FIELDS:
            value = row[name]
            if isinstance(value, (list, tuple)):
                cells.append(";".join(f"{v:.6g}" for v in value))
            elif isinstance(value, float):
                cells.append(f"{value:.6g}")
            else:
                cells.append(str(value))
        writer.writerow(cells)
    return atomic_write_text(path, buffer.getvalue())


def sweep_markdown(record: Mapping[str, Any]) -> str:
    """A Markdown table per kind of one env's sweep record: a row per level, a column per policy.

    Each cell is ``success % / median residual error`` (the neighbourhood held over the
    last fifth of the episode); a ``theory`` column holds the paper-gain expert's
    predicted neighbourhood where there is one.
    """
    rows = record["rows"]
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    lines = [f"### {record['env_id']}", ""]
    for kind in dict.fromkeys(r["kind"] for r in rows):
        lines += [f"`{kind}`: {KINDS[kind].description} ({KINDS[kind].unit})", ""]
        lines.append("| level | " + " | ".join(policies) + " | theory (expert) |")
        lines.append("|---" * (len(policies) + 2) + "|")
        for level in dict.fromkeys(r["level"] for r in rows if r["kind"] == kind):
            at = {r["policy"]: r for r in rows if r["kind"] == kind and r["level"] == level}
            cells = [
                f"{100 * at[p]['success_rate']:.0f}% / {_short(at[p]['residual_error'])}" if p in at else "-"
                for p in policies
            ]
            theory = at.get("expert", {}).get("predicted_neighbourhood")
            cells.append("-" if theory is None or not math.isfinite(theory) else _short(theory))
            lines.append(f"| {level:g} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _short(value: Any) -> str:
    return "nan" if value is None or not math.isfinite(float(value)) else f"{float(value):.3g}"
