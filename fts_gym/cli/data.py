"""``fts-gym`` commands of the experts as teachers: ``collect`` (a Minari dataset) and ``teachers`` (the study).

Each subcommand has one ``_add_<name>`` function that declares its arguments
and one ``_run_<name>`` function that parses them and calls
:mod:`fts_gym.datasets` or :mod:`fts_gym.training.teachers`; the CLI does
parsing and dispatch only.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from fts_gym.cli._common import UsageError, _int_option, _resolve_env_ids, check_out_dir, user_errors


# ---------------------------------------------------------------------- collect
def _add_collect(sub: Any) -> None:
    p = sub.add_parser(
        "collect",
        help="record expert episodes into a local Minari dataset (fts_gym/<env>/expert-v0)",
        description=(
            "Roll out the env's analytic expert (fts_gym.make_expert) for --episodes episodes, episode i reset "
            "with seed S + i, and write them as a Minari dataset with the id fts_gym/<Name>/expert-v0 under "
            "--out (Minari's datasets root: MINARI_DATASETS_PATH, else ~/.minari/datasets). The executed "
            "actions are recorded as actions, the expert's clean action in infos/expert_action (the label for "
            "behaviour cloning); --noise perturbs the executed actions (DART). The metadata holds the env "
            "spec, gains, seeds and the fts_gym version; minari.load_dataset and recover_environment work on "
            "it. Needs the 'data' extra."
        ),
    )
    p.add_argument("env_id", help="registered id (or its short name, e.g. LinearSystem-v0)")
    p.add_argument("--episodes", required=True, metavar="N", help="number of episodes (>= 1)")
    p.add_argument("--seed", default="0", metavar="S", help="reset seed of the first episode (default 0)")
    p.add_argument(
        "--gains",
        default="paper",
        choices=("paper", "tuned"),
        help="the expert's gains: the paper's defaults or the tuned ones of baselines/tuned_gains.json",
    )
    p.add_argument(
        "--noise",
        default=None,
        metavar="SIGMA",
        help="std of Gaussian noise added to the executed action (normalized units; labels stay clean)",
    )
    p.add_argument(
        "--noise-seed", default=None, metavar="S", help="seed of the noise generator (default: --seed)"
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="Minari datasets root to write under (default: MINARI_DATASETS_PATH, else ~/.minari/datasets)",
    )
    p.add_argument(
        "--dataset-id", default=None, metavar="ID", help="Minari id (default fts_gym/<Name>/expert-v0)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset with the same id")
    p.set_defaults(func=_run_collect)


def _noise_option(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"--noise expects a number, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise UsageError(f"--noise must be finite and >= 0, got {text!r}")
    return value


def _run_collect(args: argparse.Namespace) -> int:
    (env_id,) = _resolve_env_ids(args.env_id)
    episodes = _int_option("--episodes", args.episodes, 1)
    seed = _int_option("--seed", args.seed, 0)
    noise = _noise_option(args.noise)
    noise_seed = None if args.noise_seed is None else _int_option("--noise-seed", args.noise_seed, 0)
    if args.out is not None:
        check_out_dir(args.out)
    try:
        import minari  # noqa: F401
    except ImportError:
        raise UsageError("collect needs Minari: pip install 'fts_gym[data]'") from None
    from fts_gym.datasets import collect_expert_dataset

    with user_errors():
        dataset = collect_expert_dataset(
            env_id,
            episodes,
            seed=seed,
            gains=args.gains,
            noise=noise,
            dataset_id=args.dataset_id,
            noise_seed=noise_seed,
            overwrite=args.overwrite,
            root=args.out,
        )
    print(
        f"{env_id}: wrote dataset {dataset.spec.dataset_id} ({dataset.total_episodes} episodes, "
        f"{dataset.total_steps} steps) to {dataset.spec.data_path}"
    )
    return 0
