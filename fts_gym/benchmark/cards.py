"""Benchmark cards: one policy's scores on one env under the scoring protocol, and the leaderboard of them.

A card (``card.json``, schema :data:`CARD_SCHEMA`) holds everything needed to compare a policy
with the benchmark's references without rerunning anything: the protocol
(:mod:`fts_gym.evaluation.protocol`), the fts_gym version, the env and its kwargs, the policy's
description, the success rate with its Wilson interval, median and IQM time to goal, the median
ratio to the minimum-time lower bound, the paired differences in time to goal against the paper
expert and the tuned expert, violation rate and minimum clearance where the task is
constrained, effort and chattering, the normalized score (with the expert's, the tuned
expert's and the oracle's on the same episodes), the full ``summarize`` summary (the row of
``fts-gym compare``) and one record per episode. :data:`REQUIRED_KEYS` are always present;
:data:`RUN_KEYS` record how the card was made (wall time, workers) and are not part of the
result. ``card.md`` is the same in Markdown.

Cards of the built-in references for every task ship in ``fts_gym/data/cards/<env>/<policy>.json``
(:func:`shipped_cards`): a new card is ranked against them (:func:`leaderboard`), and their
per-episode records stand in for the references' rollouts when a card is scored with the
default env kwargs (the scorer checks each record's start against the episode it pairs with).
"""

from __future__ import annotations

import html
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym._version import __version__
from fts_gym.core.io import atomic_write_json, atomic_write_text, json_ready
from fts_gym.core.text import short_name
from fts_gym.envs.registry import get_task
from fts_gym.evaluation.limits import EpisodeLimit, episode_limit, limit_summary
from fts_gym.evaluation.metrics import METRICS, EpisodeResult
from fts_gym.evaluation.protocol import (
    N_BOOT,
    PROTOCOL,
    PROTOCOL_SEED,
    episode_scores,
    normalized_score,
    paired_difference,
)
from fts_gym.evaluation.statistics import iqm, summarize

__all__ = [
    "CARD_SCHEMA",
    "REQUIRED_KEYS",
    "RUN_KEYS",
    "build_card",
    "card_markdown",
    "comparable_key",
    "episode_record",
    "episodes_of_card",
    "leaderboard",
    "leaderboard_html",
    "leaderboard_markdown",
    "limits_of_card",
    "read_card",
    "shipped_cards",
    "shipped_cards_dir",
    "write_card",
]

#: Version of the card's layout (keys and their meaning).
CARD_SCHEMA = 1
#: Top-level keys every card has.
REQUIRED_KEYS = (
    "schema",
    "protocol",
    "fts_gym_version",
    "env_id",
    "env_kwargs",
    "policy",
    "episodes",
    "success_rate",
    "median_time_to_goal",
    "iqm_time_to_goal",
    "violation_rate",
    "min_clearance",
    "median_ratio_to_limit",
    "normalized_score",
    "reference_scores",
    "paired_vs_expert",
    "paired_vs_expert_tuned",
    "effort",
    "chattering",
    "summary",
    "records",
)
#: Keys that record how the card was made, not what it measured (left out when cards are compared).
RUN_KEYS = ("run",)
#: Shipped card file of a reference: ``fts_gym/data/cards/<env short name>/<policy>.json``.
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "data" / "cards"


# ---------------------------------------------------------------------- per-episode records
def episode_record(ep: EpisodeResult, limit: EpisodeLimit | None, score: float) -> dict[str, Any]:
    """One episode of a card: its metrics, start, bracket and score (non-finite values as ``None``)."""
    record: dict[str, Any] = {"episode": ep.episode, "seed": ep.seed}
    for name in METRICS:
        value = getattr(ep, "episode_return" if name == "return" else name)
        record[name] = bool(value) if name in ("success", "collision") else float(value)
    record.update(
        steps=ep.steps,
        duration=ep.duration,
        initial_state=[float(v) for v in ep.initial_state],
        limit_lower=None if limit is None else limit.lower,
        limit_upper=None if limit is None else limit.upper,
        limit_method=None if limit is None else limit.method,
        score=score,
    )
    return record


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def episodes_of_card(card: Mapping[str, Any]) -> list[EpisodeResult]:
    """The card's records as :class:`EpisodeResult` (no trajectories)."""
    out = []
    for r in card["records"]:
        values = {("episode_return" if name == "return" else name): r[name] for name in METRICS}
        for name in METRICS:
            if name not in ("success", "collision"):
                key = "episode_return" if name == "return" else name
                values[key] = _number(values[key])
        out.append(
            EpisodeResult(
                episode=int(r["episode"]),
                seed=int(r["seed"]),
                steps=int(r["steps"]),
                duration=float(r["duration"]),
                initial_state=[float(v) for v in r["initial_state"]],
                **values,
            )
        )
    return out


def limits_of_card(card: Mapping[str, Any]) -> dict[int, EpisodeLimit]:
    """``{episode: EpisodeLimit}`` from a card's records (the brackets its scores were computed with)."""
    return {
        int(r["episode"]): EpisodeLimit(
            card["env_id"],
            int(r["episode"]),
            int(r["seed"]),
            tuple(float(v) for v in r["initial_state"]),
            _number(r["limit_lower"]),
            _number(r["limit_upper"]),
            str(r["limit_method"]),
        )
        for r in card["records"]
        if r.get("limit_method") is not None
    }


# ---------------------------------------------------------------------- the card
def _rate(entry: Mapping[str, Any]) -> dict[str, Any]:
    return {"rate": entry["rate"], "k": entry["k"], "n": entry["n"], "ci": list(entry["ci"])}


def _finite(values: Sequence[float]) -> list[float]:
    return [v for v in values if math.isfinite(v)]


def build_card(
    env_id: str,
    env_kwargs: Mapping[str, Any] | None,
    policy: Mapping[str, Any],
    episodes: Sequence[EpisodeResult],
    references: Mapping[str, Sequence[EpisodeResult]],
    limits: Mapping[int, EpisodeLimit] | None,
    run: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The card of ``episodes`` (one policy on ``env_id``, protocol episodes ``0 .. n - 1``).

    Parameters
    ----------
    env_id : str
    env_kwargs : mapping, optional
    policy : mapping
        The policy's description (:class:`fts_gym.training.agents.LoadedPolicy`).
    episodes : sequence of EpisodeResult
        In episode order.
    references : mapping
        ``{"expert" | "expert_tuned" | "oracle": episodes}`` on the same episodes (those the env has).
    limits : mapping, optional
        ``{episode: EpisodeLimit}``; ``None`` for a task without a bracket.
    run : mapping, optional
        How the card was made (wall time, workers): stored under ``"run"``.
    """
    task = get_task(env_id)
    summary = summarize(episodes, n_boot=N_BOOT, seed=PROTOCOL_SEED)
    ttg = _finite([ep.time_to_goal for ep in episodes])
    scores = episode_scores(episodes, limits)
    ratio = limit_summary(episodes, limits, N_BOOT, PROTOCOL_SEED)["ratio_to_limit"] if limits else None
    clearance = _finite([ep.min_clearance for ep in episodes])
    paired = {
        name: paired_difference(episodes, references[name]) if name in references else None
        for name in ("expert", "expert_tuned")
    }
    card: dict[str, Any] = {
        "schema": CARD_SCHEMA,
        "protocol": PROTOCOL,
        "fts_gym_version": __version__,
        "env_id": task.id,
        "env_kwargs": dict(env_kwargs or {}),
        "policy": dict(policy),
        "episodes": len(episodes),
        "episode_seeds": f"{PROTOCOL_SEED} + i for i in 0..{len(episodes) - 1}",
        "constrained": bool(task.constrained),
        "success_rate": _rate(summary["rates"]["success"]),
        "median_time_to_goal": float(np.median(ttg)) if ttg else None,
        "iqm_time_to_goal": iqm(ttg) if ttg else None,
        "settled_episodes": len(ttg),
        "violation_rate": _rate(summary["rates"]["violation"]) if task.constrained else None,
        "min_clearance": float(min(clearance)) if task.constrained and clearance else None,
        "median_ratio_to_limit": ratio["median"] if ratio and ratio["n"] else None,
        "ratio_to_limit": ratio,
        "normalized_score": normalized_score(episodes, limits),
        "reference_scores": {name: normalized_score(eps, limits) for name, eps in references.items()},
        "paired_vs_expert": paired["expert"],
        "paired_vs_expert_tuned": paired["expert_tuned"],
        "effort": {k: summary["metrics"]["effort"][k] for k in ("median", "median_ci", "mean", "mean_ci")},
        "chattering": {
            k: summary["metrics"]["chattering"][k] for k in ("median", "median_ci", "mean", "mean_ci")
        },
        "summary": summary,
        "records": [
            episode_record(ep, episode_limit(ep, limits), score) for ep, score in zip(episodes, scores)
        ],
        "run": dict(run or {}),
    }
    return json_ready(card)


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}" if isinstance(value, float) else str(value)


def _ci(entry: Mapping[str, Any] | None, key: str = "ci", scale: float = 1.0) -> str:
    if not entry:
        return "-"
    lo, hi = entry[key]
    if lo is None or hi is None:
        return "-"
    return f"[{_fmt(scale * lo)}, {_fmt(scale * hi)}]"


def card_markdown(card: Mapping[str, Any]) -> str:
    """``card.md``: the card's numbers as a short Markdown report."""
    policy = card["policy"]
    sr = card["success_rate"]
    lines = [
        f"# {policy.get('name', policy.get('spec'))} on {card['env_id']}",
        "",
        f"Protocol {card['protocol']}, fts_gym {card['fts_gym_version']}, {card['episodes']} episodes "
        f"(reset seeds {card['episode_seeds']}), env kwargs `{json.dumps(card['env_kwargs'], sort_keys=True)}`.",
        f"Policy: `{json.dumps(policy, sort_keys=True)}`.",
        "",
        "| quantity | value | 95% interval |",
        "| --- | --- | --- |",
        f"| normalized score (100 = physical limit) | {_fmt(card['normalized_score'])} | |",
        f"| success | {100 * sr['rate']:.1f}% ({sr['k']}/{sr['n']}) | {_ci(sr, scale=100)} % (Wilson) |",
        f"| median time to goal (s) | {_fmt(card['median_time_to_goal'])} | |",
        f"| IQM time to goal (s) | {_fmt(card['iqm_time_to_goal'])} | |",
        f"| median ratio to the minimum-time lower bound | {_fmt(card['median_ratio_to_limit'])} | "
        f"{_ci(card.get('ratio_to_limit'))} |",
    ]
    for name in ("expert", "expert_tuned"):
        paired = card[f"paired_vs_{name}"]
        if paired:
            lines.append(
                f"| time to goal minus {name}'s, median over {paired['n_pairs']} paired episodes (s) | "
                f"{_fmt(paired['median'])} | {_ci(paired, 'median_ci')} |"
            )
    if card["violation_rate"] is not None:
        vr = card["violation_rate"]
        lines.append(
            f"| violation rate | {100 * vr['rate']:.1f}% ({vr['k']}/{vr['n']}) | {_ci(vr, scale=100)} % |"
        )
        lines.append(f"| minimum clearance (m) | {_fmt(card['min_clearance'])} | |")
    lines += [
        f"| effort, median (u^2 s) | {_fmt(card['effort']['median'])} | {_ci(card['effort'], 'median_ci')} |",
        f"| chattering, median (1/s) | {_fmt(card['chattering']['median'])} | {_ci(card['chattering'], 'median_ci')} |",
        "",
        "Reference scores on the same episodes: "
        + (", ".join(f"{k} {_fmt(v)}" for k, v in card["reference_scores"].items()) or "none")
        + ".",
        "",
        "Per-episode records: `card.json`, key `records`.",
        "",
    ]
    return "\n".join(lines)


def write_card(out_dir: str | os.PathLike[str], card: Mapping[str, Any]) -> Path:
    """Write ``out_dir/<env short name>/card.json`` and ``card.md`` atomically; return the JSON path."""
    folder = Path(out_dir) / short_name(card["env_id"])
    folder.mkdir(parents=True, exist_ok=True)
    path = atomic_write_json(folder / "card.json", card, null_nonfinite=True)
    atomic_write_text(folder / "card.md", card_markdown(card))
    return path


def read_card(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A card from its JSON file, with its schema and required keys checked.

    Raises
    ------
    ValueError
        Unreadable JSON, another schema, or a missing key (the message names the file).
    """
    try:
        with open(path, encoding="utf-8") as fh:
            card = json.load(fh)
    except (OSError, ValueError) as exc:
        raise ValueError(f"card {str(path)!r} is unreadable ({exc})") from None
    if not isinstance(card, dict) or card.get("schema") != CARD_SCHEMA:
        got = card.get("schema") if isinstance(card, dict) else type(card).__name__
        raise ValueError(f"card {str(path)!r} has schema {got!r}, expected {CARD_SCHEMA}")
    missing = [key for key in REQUIRED_KEYS if key not in card]
    if missing:
        raise ValueError(f"card {str(path)!r} lacks the keys {missing}")
    return card


def shipped_cards_dir() -> Path:
    """``fts_gym/data/cards``: the reference cards of every built-in task."""
    return SHIPPED_DIR


def shipped_cards(env_id: str | None = None) -> list[Path]:
    """The shipped card files (of one env, or all), sorted."""
    root = shipped_cards_dir()
    if env_id is not None:
        root = root / short_name(get_task(env_id).id)
    return sorted(root.glob("*.json") if env_id is not None else root.glob("*/*.json"))


# ---------------------------------------------------------------------- the leaderboard
def comparable_key(card: Mapping[str, Any]) -> tuple[int, str, str, int]:
    """What two cards must share to be ranked together: protocol, env id, env kwargs, episodes."""
    return (
        int(card["protocol"]),
        str(card["env_id"]),
        json.dumps(card["env_kwargs"], sort_keys=True),
        int(card["episodes"]),
    )


def _rank_key(card: Mapping[str, Any]) -> tuple[float, float, float]:
    score = card["normalized_score"]
    ttg = card["median_time_to_goal"]
    return (
        -(score if score is not None else -math.inf),
        -card["success_rate"]["rate"],
        ttg if ttg is not None else math.inf,
    )


def leaderboard(
    cards: Sequence[tuple[str, Mapping[str, Any]]],
) -> dict[tuple[int, str, str, int], list[dict[str, Any]]]:
    """Rows per comparable group (:func:`comparable_key`), ranked.

    Ranked by normalized score (higher first), then success rate, then median time to goal
    (a task without a bracket ranks by the last two).

    Parameters
    ----------
    cards : sequence of (source, card)
        ``source`` is shown beside the policy (``shipped`` or the file).
    """
    groups: dict[tuple[int, str, str, int], list[tuple[str, Mapping[str, Any]]]] = {}
    for source, card in cards:
        groups.setdefault(comparable_key(card), []).append((source, card))
    out: dict[tuple[int, str, str, int], list[dict[str, Any]]] = {}
    for key in sorted(groups):
        ranked = sorted(groups[key], key=lambda item: _rank_key(item[1]))
        out[key] = [
            {
                "rank": i + 1,
                "policy": card["policy"].get("name", card["policy"].get("spec")),
                "source": source,
                "normalized_score": card["normalized_score"],
                "success": card["success_rate"]["rate"],
                "success_ci": card["success_rate"]["ci"],
                "median_time_to_goal": card["median_time_to_goal"],
                "iqm_time_to_goal": card["iqm_time_to_goal"],
                "median_ratio_to_limit": card["median_ratio_to_limit"],
                "violation_rate": None if card["violation_rate"] is None else card["violation_rate"]["rate"],
                "min_clearance": card["min_clearance"],
            }
            for i, (source, card) in enumerate(ranked)
        ]
    return out


_COLUMNS = (
    ("rank", "#"),
    ("policy", "policy"),
    ("normalized_score", "score"),
    ("success", "success"),
    ("median_time_to_goal", "median time to goal (s)"),
    ("iqm_time_to_goal", "IQM time to goal (s)"),
    ("median_ratio_to_limit", "time / limit"),
    ("violation_rate", "violations"),
    ("min_clearance", "min clearance"),
    ("source", "card"),
)


def _cell(row: Mapping[str, Any], key: str) -> str:
    value = row[key]
    if key == "success":
        lo, hi = row["success_ci"]
        return f"{100 * value:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"
    if key == "violation_rate" and value is not None:
        return f"{100 * value:.0f}%"
    if key == "normalized_score" and value is not None:
        return f"{value:.1f}"
    return _fmt(value) if not isinstance(value, str) else value


def _heading(key: tuple[int, str, str, int]) -> str:
    protocol, env_id, kwargs, episodes = key
    return f"{env_id} (protocol {protocol}, env kwargs {kwargs}, {episodes} episodes)"


def leaderboard_markdown(boards: Mapping[tuple[int, str, str, int], Sequence[Mapping[str, Any]]]) -> str:
    """One Markdown table per comparable group."""
    parts = []
    for key, rows in boards.items():
        lines = [f"## {_heading(key)}", "", "| " + " | ".join(h for _, h in _COLUMNS) + " |"]
        lines.append("|" + "---|" * len(_COLUMNS))
        lines += ["| " + " | ".join(_cell(row, k) for k, _ in _COLUMNS) + " |" for row in rows]
        parts.append("\n".join(lines))
    return "\n\n".join(parts) + "\n"


def leaderboard_html(boards: Mapping[tuple[int, str, str, int], Sequence[Mapping[str, Any]]]) -> str:
    """The same tables as a standalone HTML page."""
    body = []
    for key, rows in boards.items():
        head = "".join(f"<th>{html.escape(h)}</th>" for _, h in _COLUMNS)
        cells = "".join(
            "<tr>" + "".join(f"<td>{html.escape(_cell(row, k))}</td>" for k, _ in _COLUMNS) + "</tr>"
            for row in rows
        )
        body.append(f"<h2>{html.escape(_heading(key))}</h2>\n<table><tr>{head}</tr>{cells}</table>")
    return (
        '<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>fts_gym leaderboard</title></head><body>\n'
        + "\n".join(body)
        + "\n</body></html>\n"
    )
