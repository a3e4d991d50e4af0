"""Sphinx extension of the fts_gym site: pages generated from the task registry and the committed results.

On ``builder-inited`` it writes Markdown into ``docs/generated/`` (not tracked; rebuilt on every
build): one page per registered task (``generated/tasks/<Name>-vK.md``), the result tables
(``generated/*.inc.md``, included by the hand-written pages) and the API reference, one page per
layer (``generated/api/<layer>.md``). Every number comes from a committed results file:
``baselines/results/<task>/**/summary.json``, ``train/results/comparison.json`` and
``baselines/robustness/<task>.md``.

It also turns the Markdown sections of the env class docstrings (``## Action Space`` and pipe
tables) into reStructuredText for autodoc (``autodoc-process-docstring``).
"""

from __future__ import annotations

import importlib
import inspect
import json
import math
import os
import pkgutil
import re
import shutil
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym

import fts_gym
import fts_gym.tasks
from fts_gym.controllers import exact_settling_time
from fts_gym.controllers.barrier import paper_settling_time_bound
from fts_gym.core.data import data_path
from fts_gym.envs.registry import tasks

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
GENERATED = DOCS / "generated"
BASELINES = ROOT / "baselines"
COMPARISON = ROOT / "train" / "results" / "comparison.json"

#: The API reference: one page per layer, top layer first (the order of CONTRIBUTING.md).
LAYERS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("cli", "The fts-gym command: parsing and dispatch", ("fts_gym.cli",)),
    ("experiments", "Robustness sweeps", ("fts_gym.experiments",)),
    (
        "training",
        "Training: stable-baselines3 glue, safe learners, behaviour cloning, job runners",
        ("fts_gym.training",),
    ),
    ("datasets", "Expert datasets (Minari)", ("fts_gym.datasets",)),
    ("benchmark", "Baseline reports, tables, figures, the expert tuner, the bench", ("fts_gym.benchmark",)),
    ("evaluation", "Metrics, rollouts, statistics, limits", ("fts_gym.evaluation",)),
    ("tasks", "Task records, make_expert, tuned gains", ("fts_gym.tasks",)),
    ("optimal", "Minimum-time brackets (the physical limit)", ("fts_gym.optimal",)),
    ("analysis", "Scalar finite-time conditions", ("fts_gym.analysis",)),
    (
        "controllers",
        "The paper's laws, baselines and learned policies",
        ("fts_gym.controllers", "fts_gym.policies"),
    ),
    (
        "envs",
        "Gymnasium envs, wrappers, the registry, the SB3 adapter",
        ("fts_gym.envs", "fts_gym.wrappers", "fts_gym.sb3"),
    ),
    ("systems", "Dynamics and exact zero-order-hold steps", ("fts_gym.systems",)),
    ("core", "Validation, bounded file input, atomic output, package data", ("fts_gym.core",)),
)

#: Figures of the paper's simulations (``fts-gym figures``) that belong to a task, by the task's name.
PAPER_FIGURES: Mapping[str, tuple[tuple[str, str], ...]] = {
    "UnicycleTracking": (
        ("fig_tracking_trajectory.png", "Actual and desired trajectories"),
        ("fig_tracking_error.png", "Deviation from the desired trajectory"),
    ),
    "ObstacleReaching": (
        ("fig_obstacle_path.png", "Vehicle path around the obstacle"),
        ("fig_obstacle_distance.png", "Distance of the vehicle from the goal"),
        ("fig_barrier_scene.png", "Working domain of Theorem BF FTS"),
    ),
    "NIntegrator": (("fig_nintegrator_states.png", "Time evolution of the system states"),),
}

#: Display names of the policies in the committed results.
POLICY_LABELS = {
    "expert": "Expert (paper gains)",
    "expert_tuned": "Expert, tuned gains",
    "exponential": "Exponential (alpha = 1 / LQR), tuned",
    "oracle": "Oracle (open-loop minimum time)",
    "expert+filter": "Expert behind the safety filter",
    "ppo": "PPO",
    "sac": "SAC",
    "ppo+filter": "PPO + safety filter",
    "ppo_lagrangian": "PPO-Lagrangian",
}
REFERENCES = ("expert_tuned", "exponential", "oracle")
ROLE = re.compile(r"(?<![`\w]):(?P<role>[a-z]+(?::[a-z]+)?):`")


# ----------------------------------------------------------------------------- formatting
def number(x: Any, digits: int = 3) -> str:
    """``x`` with ``digits`` significant digits; ``-`` for None or NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    x = float(x)
    if x == 0:
        return "0"
    if abs(x) < 1e-3 or abs(x) >= 1e5:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def percent(rate: Any) -> str:
    """A rate in [0, 1] as a percentage with at most one decimal."""
    if rate is None:
        return "-"
    return f"{100 * float(rate):.1f}".rstrip("0").rstrip(".") + "%"


def interval(ci: Sequence[Any] | None, scale: float = 1.0) -> str:
    """``[lo, hi]`` (scaled), or nothing when there is no interval."""
    if not ci or ci[0] is None:
        return ""
    return f" [{number(scale * ci[0])}, {number(scale * ci[1])}]"


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A Markdown pipe table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def myst_roles(text: str) -> str:
    """reStructuredText roles (``:class:`x```) as MyST roles (``{class}`x```)."""
    return ROLE.sub(lambda m: "{" + m.group("role") + "}`", text)


def docstring(obj: Any) -> str:
    """The cleaned docstring of ``obj`` (empty when it has none)."""
    return inspect.cleandoc(obj.__doc__ or "")


def eval_rst(text: str) -> str:
    """``text`` (reStructuredText) as a MyST ``eval-rst`` block."""
    return "```{eval-rst}\n" + text.strip() + "\n```\n"


def read_json(path: Path) -> dict[str, Any]:
    with path.open(encoding="utf-8") as f:
        return json.load(f)


def relative(path: Path, start: Path) -> str:
    """``path`` relative to the folder ``start`` (POSIX), for links and images in generated pages."""
    return Path(os.path.relpath(path, start)).as_posix()


# ----------------------------------------------------------------------------- results
def baseline_summaries(short: str) -> dict[str, dict[str, Any]]:
    """The committed ``fts-gym baseline`` summaries of one task: the expert and its reference policies."""
    folder = BASELINES / "results" / short
    found: dict[str, dict[str, Any]] = {}
    if (folder / "summary.json").is_file():
        found["expert"] = read_json(folder / "summary.json")
    for name in REFERENCES:
        if (folder / name / "summary.json").is_file():
            found[name] = read_json(folder / name / "summary.json")
    return found


def baseline_rows(summaries: Mapping[str, Mapping[str, Any]]) -> list[list[str]]:
    rows = []
    for name, s in summaries.items():
        ttg = s["metrics"]["time_to_goal"]
        exact = s.get("exact_settling_time") or {}
        ratio = exact.get("ratio_to_bound") or {}
        limit = s.get("ratio_to_limit") or {}
        rows.append(
            [
                POLICY_LABELS.get(name, name),
                percent(s["rates"]["success"]["rate"]) + interval(s["rates"]["success"]["ci"], 100),
                number(ttg["median"]) + interval(ttg["median_ci"]),
                number(exact.get("median")),
                number(ratio.get("median")) if ratio else "-",
                number(limit.get("median")),
                percent(s["rates"]["violation"]["rate"]),
            ]
        )
    return rows


BASELINE_HEADER = (
    "policy",
    "success [95% Wilson]",
    "time to goal (s), median [95% CI]",
    "exact settling time (s), median",
    "exact / theorem's bound, median",
    "time / physical limit, median",
    "violation rate",
)


def baseline_table(short: str) -> str:
    """The baseline table of one task, or a sentence saying there is none."""
    summaries = baseline_summaries(short)
    if not summaries:
        return "No committed baseline results for this task.\n"
    return table(BASELINE_HEADER, baseline_rows(summaries))


def comparison() -> dict[str, Any] | None:
    return read_json(COMPARISON) if COMPARISON.is_file() else None


def comparison_rows(env_id: str, data: Mapping[str, Any]) -> list[list[str]]:
    """One row per reference policy and one per learner (IQM over its seeds) of ``comparison.json``."""
    s = data["summaries"].get(env_id)
    if s is None:
        return []
    rows = []
    ratios = s.get("limit_ratio", {})
    for name in ("expert", "expert+filter", *REFERENCES):
        if name not in s:
            continue
        r = s[name]
        rows.append(
            [
                POLICY_LABELS.get(name, name),
                percent(r["rates"]["success"]["rate"]),
                number(r["metrics"]["time_to_goal"]["median"]),
                number(ratios.get(name, {}).get("median")),
                percent(r["rates"]["violation"]["rate"]),
                "-",
            ]
        )
    for learner, agg in s.get("across_seeds", {}).items():
        seeds = ", ".join(percent(x) for x in agg["success"]["per_group"])
        worst = max(agg["violation"]["per_group"])
        rows.append(
            [
                f"{POLICY_LABELS.get(learner, learner)} (IQM of {agg['success']['n_groups']} seeds)",
                percent(agg["success"]["iqm"]),
                number(agg["time_to_goal_median"]["iqm"]),
                number(agg["limit_ratio_median"]["iqm"]),
                percent(agg["violation"]["iqm"]) + (f" (worst seed {percent(worst)})" if worst > 0 else ""),
                seeds,
            ]
        )
    return rows


COMPARISON_HEADER = (
    "policy",
    "success",
    "time to goal (s), median",
    "time / physical limit, median",
    "violation rate",
    "success per seed",
)


def comparison_table(env_id: str, data: Mapping[str, Any] | None) -> str:
    rows = comparison_rows(env_id, data) if data else []
    if not rows:
        return "No committed comparison results for this task.\n"
    return table(COMPARISON_HEADER, rows)


def comparison_preamble(data: Mapping[str, Any]) -> str:
    return (
        f"From `train/results/comparison.json`, written by `{data['command']}`: "
        f"{data['episodes']} deterministic episodes per policy, episode *i* reset with seed "
        f"{data['eval_seed']} + *i* for every policy, learners trained with seeds "
        f"{', '.join(str(s) for s in data['seeds'])} and evaluated at the "
        f"`--checkpoint {data['checkpoint']}` checkpoint. A learner's row is the interquartile mean "
        "(IQM) over its seeds; the full tables with per-seed rows and intervals are in "
        "`train/results/comparison.md`.\n"
    )


def training_rows(data: Mapping[str, Any]) -> list[list[str]]:
    """Per task and learner: the training budget and wall time of the committed runs."""
    grouped: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for run in data.get("training", []):
        learner = run["policy"].rsplit("_seed", 1)[0]
        grouped.setdefault((run["env_id"], learner), []).append(run)
    rows = []
    for (env_id, learner), runs in grouped.items():
        steps = sorted({int(r["num_timesteps"]) for r in runs})
        minutes = sum(float(r["train_wall_time"]) for r in runs) / 60
        rows.append(
            [
                f"`{env_id}`",
                POLICY_LABELS.get(learner, learner),
                str(len(runs)),
                ", ".join(f"{s:,}" for s in steps),
                f"{minutes:.1f}",
            ]
        )
    return rows


# ----------------------------------------------------------------------------- pages
def task_figures(short: str, page_dir: Path) -> list[str]:
    """Image lines of the task's figures: its expert episode (``docs/generate_task_media.py``), then the committed ones.

    The committed figures are those of the paper's simulations, the settling times and the
    robustness sweep, where the task has them.
    """
    name = short.rsplit("-v", 1)[0]
    figures = [
        (
            DOCS / "_static" / "figures" / f"{short}-expert.png",
            "One episode of the paper's expert: first and last frames rendered by the env, and the error "
            "norm with the goal tolerance and the time to goal (`python docs/generate_task_media.py`)",
        )
    ]
    figures += [(BASELINES / "figures" / f, caption) for f, caption in PAPER_FIGURES.get(name, ())]
    figures.append(
        (
            BASELINES / "figures" / f"settling_vs_bound_{short}.png",
            "Exact settling time against the theorem's bound",
        )
    )
    figures.append((BASELINES / "robustness" / f"{short}.png", "Robustness sweep (`fts-gym robustness`)"))
    lines = []
    for path, caption in figures:
        if path.is_file():
            lines += [f"```{{figure}} {relative(path, page_dir)}", ":width: 90%", "", caption, "```", ""]
    return lines


def expert_class(record: Any) -> type:
    """The class of the task's paper expert (built on a default env)."""
    env = record.env_class()
    law = record.experts["finite_time"]
    try:
        return type(law.build(env, dict(law.default_gains), {}))
    finally:
        env.close()


def record_facts(record: Any) -> str:
    laws = ", ".join(f"`{name}`" for name in record.experts)
    gains = ", ".join(f"`{k} = {v}`" for k, v in record.experts["finite_time"].default_gains.items())
    sweep = ", ".join(f"`{k}`" for k in (record.robustness_sweep or {}))
    rows = [
        ["id", f"`{record.id}`"],
        ["env class", f"{{class}}`~{record.env_class.__module__}.{record.env_class.__qualname__}`"],
        ["native vector env", "yes" if record.vector_env_class else "no"],
        ["episode length", f"{record.max_episode_steps} steps"],
        ["expert laws", laws],
        ["paper expert's gains", gains],
        [
            "minimum-time bracket",
            "yes" + (" (exact)" if record.exact_bracket else "") if record.minimum_time else "no",
        ],
        ["safety constraint", "yes (`cost` > 0 inside the safe distance)" if record.constrained else "no"],
        [
            "hyperparameter file",
            f"`fts_gym/data/hyperparams/{record.hyperparams.name}`" if record.hyperparams else "-",
        ],
        ["robustness sweep", sweep or "-"],
    ]
    return table(("", ""), rows)


def task_page(record: Any, data: Mapping[str, Any] | None, page_dir: Path) -> str:
    short = record.short_name
    env_doc = docstring(record.env_class)
    summary, _, body = env_doc.partition("\n")
    expert = expert_class(record)
    record_module = next((m for m in _task_modules() if getattr(m, "TASK", None) is record), None)
    gif = DOCS / "_static" / "gifs" / f"{short}.gif"
    lines = [
        f"# {short}",
        "",
        f'{myst_roles(summary)} `gym.make("{record.id}")`; {record.description}.',
        "",
    ]
    if gif.is_file():
        lines += [
            f"```{{figure}} {relative(gif, page_dir)}",
            f":alt: The paper's expert on {short}",
            "",
            'The paper\'s expert, rendered by the env (`render_mode="rgb_array"`, '
            "`python docs/generate_task_media.py`).",
            "```",
            "",
        ]
    lines += ["## The task record", "", record_facts(record), "", myst_roles(body).strip(), ""]
    lines += ["## The theorem and the expert", ""]
    if record_module is not None and record_module.__doc__:
        lines += [eval_rst(docstring(record_module)), ""]
    lines += [
        f"The expert is {{class}}`~{expert.__module__}.{expert.__qualname__}`, built by "
        f"`fts_gym.make_expert(env)`:",
        "",
        eval_rst(
            f".. autoclass:: {expert.__module__}.{expert.__qualname__}\n   :no-index:\n   :members: predict"
        ),
        "",
        "## Results",
        "",
        "The expert and its reference policies, 100 seeded episodes (`fts-gym baseline`, "
        f"`baselines/results/{short}/`):",
        "",
        baseline_table(short),
        "",
    ]
    if data is not None:
        lines += [
            "Against the learned policies (`fts-gym compare --jobs 2`, `train/results/comparison.json`):",
            "",
        ]
        lines += [comparison_table(record.id, data), ""]
    robustness = BASELINES / "robustness" / f"{short}.md"
    if robustness.is_file():
        lines += [
            "The robustness sweep (`fts-gym robustness`) is on the [robustness page](../../robustness.md).",
            "",
        ]
    lines += ["## Figures", "", *task_figures(short, page_dir)]
    return "\n".join(lines)


def _task_modules() -> list[Any]:
    return [
        importlib.import_module(f"fts_gym.tasks.{m.name}")
        for m in pkgutil.iter_modules(fts_gym.tasks.__path__)
    ]


def robustness_page_include() -> str:
    """Every committed robustness table, one section per task."""
    lines = []
    for record in tasks():
        short = record.short_name
        md = BASELINES / "robustness" / f"{short}.md"
        if not md.is_file():
            continue
        lines += [
            f"# {short}",
            "",
            f"![{short}](/{relative(BASELINES / 'robustness' / f'{short}.png', DOCS)})",
            "",
        ]
        text = md.read_text(encoding="utf-8")
        text = re.sub(r"^### .*\n", "", text, count=1)  # the task is this section's title
        text = re.sub(r"^#### ", "## ", text, flags=re.M)
        lines += [text.strip(), ""]
    return "\n".join(lines)


def results_include(data: Mapping[str, Any] | None) -> str:
    lines = ["# The experts (`fts-gym baseline`)", ""]
    for record in tasks():
        lines += [f"## {record.short_name}", "", baseline_table(record.short_name), ""]
    if data is not None:
        lines += ["# Experts against learned policies (`fts-gym compare`)", "", comparison_preamble(data), ""]
        for record in tasks():
            lines += [f"## {record.short_name}", "", comparison_table(record.id, data), ""]
    return "\n".join(lines)


def training_include(data: Mapping[str, Any] | None) -> str:
    if data is None:
        return "No committed comparison.\n"
    header = ("task", "learner", "runs", "training steps", "training wall time, all runs (min)")
    total = sum(float(r["train_wall_time"]) for r in data.get("training", [])) / 60
    return (
        table(header, training_rows(data))
        + f"\nTraining time summed over the {len(data.get('training', []))} runs: {total:.0f} min "
        "(`train/results/comparison.json`, field `training`).\n"
    )


def datasets_include() -> str:
    """The committed expert datasets, from their Minari metadata."""
    root = Path(data_path("datasets"))
    rows = []
    for meta in sorted(root.glob("fts_gym/*/*/data/metadata.json")):
        info = read_json(meta)
        rows.append(
            [
                f"`{info['dataset_id']}`",
                f"`{info['env_id']}`",
                str(info["total_episodes"]),
                str(info["total_steps"]),
                f"{info['gains']} gains, DART noise {info['noise_std']}",
            ]
        )
    if not rows:
        return "No committed datasets.\n"
    return table(("dataset", "task", "episodes", "steps", "expert"), rows)


TEACHERS = ROOT / "train" / "results" / "teachers" / "teachers.json"
TEACHER_LABELS = {
    "bc": "behaviour cloning",
    "dagger": "DAgger",
    "ppo": "PPO from scratch",
    "ppo+bc": "PPO from BC",
}


def teachers_include() -> str:
    """The teachers study (``fts-gym teachers``): success and env steps to 90% per method and task."""
    if not TEACHERS.is_file():
        return "No committed teachers study.\n"
    data = read_json(TEACHERS)
    header = (
        "task",
        "learner",
        "success, IQM over seeds",
        "time to goal (s), IQM",
        "seeds at 90%",
        "env steps to 90%, median",
    )
    rows = []
    for env_id, entry in data["summary"].items():
        for method, m in entry["methods"].items():
            rows.append(
                [
                    f"`{env_id}`",
                    TEACHER_LABELS.get(method, method),
                    percent(m["success_iqm"]["iqm"]),
                    number(m["time_to_goal_iqm"]["iqm"]),
                    f"{m['seeds_reaching_90']}/{len(m['seeds'])}",
                    f"{m['steps_to_90_median']:,.0f}" if m.get("steps_to_90_median") is not None else "-",
                ]
            )
    return table(header, rows)


def settling_include() -> str:
    """Exact settling time against the theorem's bound in the committed baselines (``fts-gym baseline``)."""
    header = (
        "task",
        "episodes",
        "exact settling time (s), median",
        "exact / bound, median",
        "exact / bound, largest",
        "episodes above the bound",
    )
    rows = []
    for record in tasks():
        s = baseline_summaries(record.short_name).get("expert")
        exact = (s or {}).get("exact_settling_time")
        if not exact:
            continue
        ratio = exact.get("ratio_to_bound") or {}
        rows.append(
            [
                f"`{record.id}`",
                str(exact["n"]),
                number(exact["median"]),
                number(ratio.get("median")),
                number(ratio.get("max")),
                str(exact["above_bound"]) if ratio.get("n") else "no bound",
            ]
        )
    return table(header, rows)


def barrier_bound_include() -> str:
    """The barrier theorem's bound against the exact settling time from the origin (computed at build time)."""
    env = gym.make("fts_gym/ObstacleReaching-v0")
    try:
        expert = fts_gym.make_expert(env)
        obs, _ = env.reset(options={"initial_state": [0.0, 0.0]})
        bound, _ = paper_settling_time_bound(expert, obs)
        exact = exact_settling_time(expert, obs)
    finally:
        env.close()
    return (
        f"From the origin, the proof's bound evaluated on a grid "
        f"(`fts_gym.controllers.barrier.paper_settling_time_bound`, which can only underestimate it) is "
        f"{bound:.2e} s, against an exact settling time of {exact:.2f} s "
        "(`fts_gym.controllers.exact_settling_time`), computed when this page was built.\n"
    )


def api_page(layer: str, title: str, packages: Sequence[str]) -> str:
    lines = [f"# {layer}", "", title + ".", ""]
    for package in packages:
        for name in _modules(package):
            lines += [f"## `{name}`", "", eval_rst(f".. automodule:: {name}\n   :ignore-module-all:"), ""]
    return "\n".join(lines)


def _modules(package: str) -> list[str]:
    """``package`` and its public submodules (no ``_private`` ones), depth first."""
    module = importlib.import_module(package)
    names = [package]
    path = getattr(module, "__path__", None)
    if path is None:
        return names
    for info in sorted(pkgutil.iter_modules(path), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        names += _modules(f"{package}.{info.name}")
    return names


def generate() -> None:
    """Write every generated page under ``docs/generated/`` (replacing the previous ones)."""

    if GENERATED.exists():
        shutil.rmtree(GENERATED)
    (GENERATED / "tasks").mkdir(parents=True)
    (GENERATED / "api").mkdir(parents=True)
    data = comparison()
    for record in tasks():
        page_dir = GENERATED / "tasks"
        (page_dir / f"{record.short_name}.md").write_text(task_page(record, data, page_dir), encoding="utf-8")
    (GENERATED / "results.inc.md").write_text(results_include(data), encoding="utf-8")
    (GENERATED / "robustness.inc.md").write_text(robustness_page_include(), encoding="utf-8")
    (GENERATED / "training.inc.md").write_text(training_include(data), encoding="utf-8")
    (GENERATED / "datasets.inc.md").write_text(datasets_include(), encoding="utf-8")
    (GENERATED / "teachers.inc.md").write_text(teachers_include(), encoding="utf-8")
    (GENERATED / "settling.inc.md").write_text(settling_include(), encoding="utf-8")
    (GENERATED / "barrier_bound.inc.md").write_text(barrier_bound_include(), encoding="utf-8")
    for layer, title, packages in LAYERS:
        (GENERATED / "api" / f"{layer}.md").write_text(api_page(layer, title, packages), encoding="utf-8")


# ----------------------------------------------------------------------------- autodoc
HEADING = re.compile(r"^#{2,4} +(?P<title>.+)$")
TABLE_ROW = re.compile(r"^\|.*\|$")
TABLE_RULE = re.compile(r"^\|[\s:|-]+\|$")


def markdown_sections_to_rst(lines: list[str]) -> list[str]:
    """Markdown headings as rubrics and pipe tables as list-tables; other lines unchanged."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        heading = HEADING.match(line)
        if heading:
            out += [f".. rubric:: {heading.group('title')}", ""]
            i += 1
            continue
        if TABLE_ROW.match(line.strip()) and i + 1 < len(lines) and TABLE_RULE.match(lines[i + 1].strip()):
            rows = []
            while i < len(lines) and TABLE_ROW.match(lines[i].strip()):
                if not TABLE_RULE.match(lines[i].strip()):
                    rows.append([c.strip() or " " for c in lines[i].strip()[1:-1].split("|")])
                i += 1
            if out and out[-1].strip():
                out.append("")
            out += [".. list-table::", "   :header-rows: 1", ""]
            for row in rows:
                out.append(f"   * - {row[0]}")
                out += [f"     - {cell}" for cell in row[1:]]
            out.append("")
            continue
        out.append(line)
        i += 1
    return out


UNDERLINE = re.compile(r"^([-=~^\"'`#*+])\1{2,}$")


def section_titles_to_rubrics(lines: list[str]) -> list[str]:
    """reStructuredText section titles as rubrics: a docstring is not a document, it has no sections."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        follows_blank = i == 0 or not lines[i - 1].strip()
        if follows_blank and line.strip() and i + 1 < len(lines) and UNDERLINE.match(lines[i + 1].strip()):
            indent = line[: len(line) - len(line.lstrip())]
            out += [f"{indent}.. rubric:: {line.strip()}", ""]
            i += 2
            if i < len(lines) and not lines[i].strip():
                i += 1
            continue
        out.append(line)
        i += 1
    return out


def process_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    if any(HEADING.match(line) for line in lines) or any(TABLE_RULE.match(line.strip()) for line in lines):
        lines[:] = markdown_sections_to_rst(lines)
    lines[:] = section_titles_to_rubrics(lines)


def builder_inited(app: Any) -> None:
    generate()


def setup(app: Any) -> dict[str, Any]:
    app.connect("builder-inited", builder_inited)
    app.connect("autodoc-process-docstring", process_docstring)
    return {"version": "1", "parallel_read_safe": True}
