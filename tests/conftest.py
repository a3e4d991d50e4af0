"""Shared test configuration: headless rendering, single-threaded torch, hypothesis profile."""

from __future__ import annotations

import os
from pathlib import Path

# Headless machines (CI, containers) have no display: pygame's dummy video driver
# lets render_mode="human" open a window that is never shown.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

import fts_gym  # noqa: E402,F401  (registers the envs)

try:  # the shared 2-core machine: never let torch spawn a thread per core
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover - torch is part of the test extra
    pass

# Property tests, two profiles (HYPOTHESIS_PROFILE selects one; "fts_gym" is the former name of "ci").
# "ci", the default: bounded (a few seconds per test), no deadline (shared CPU), derandomized so that a
# CI failure reproduces locally with the same examples.
settings.register_profile(
    "ci",
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("fts_gym", settings.get_profile("ci"))
# "long", a local run that explores: random examples (a failure is kept in .hypothesis/ and replayed
# first by the next run), 50 times as many (CONTRIBUTING.md, "Running the checks").
settings.register_profile(
    "long",
    max_examples=3000,
    deadline=None,
    derandomize=False,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


# Modules whose module-scoped fixtures train, compare or start Ray: under pytest-xdist (``-n 2`` with
# ``--dist loadgroup``, pyproject.toml) each runs on one worker, so its fixture is built once and
# two local Ray instances never compete for the 2 CPUs. The other tests spread one by one.
ONE_WORKER_MODULES = {
    "test_compare",
    "test_compare_references",
    "test_evaluate",
    "test_policies",
    "test_task_pipeline",
    "test_training_bc",
    "test_training_interrupt",
    "test_training_ray",
    "test_training_warm_cli",
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        module = item.module.__name__.rpartition(".")[2] if isinstance(item, pytest.Function) else ""
        if module in ONE_WORKER_MODULES:
            item.add_marker(pytest.mark.xdist_group(module))


def family(env_id: str) -> str:
    """The id of the most basic registered task whose env class ``env_id``'s derives from (itself if none).

    A level or variant (``NIntegrator6-v0``, ``ScalarTrackingSaturated-v0``) subclasses a task's env and
    keeps its physics, observation layout and arguments; the tests that branch on a task's layout
    branch on its family.
    """
    from fts_gym.envs.registry import get_task, tasks

    cls = get_task(env_id).env_class
    by_class = {record.env_class: record.id for record in tasks()}
    return [by_class[c] for c in cls.__mro__ if c in by_class][-1]


def smoke_ids() -> tuple[str, ...]:
    """Each task family once, and each task whose bracket is not its family's (a code path of its own).

    For the tests that run a whole comparison (a training job per env and seed): a level or variant
    with its family's bracket and experts (NIntegrator6-v0, LinearSystemSaturated-v0) runs exactly its
    family's code with other parameters there, and its own parts are covered per id elsewhere.
    """
    from fts_gym.envs.registry import get_task

    seen: set[tuple[str, object]] = set()
    ids = []
    for env_id in fts_gym.ENV_IDS:
        key = (family(env_id), get_task(env_id).minimum_time)
        if key not in seen:
            seen.add(key)
            ids.append(env_id)
    return tuple(ids)


@pytest.fixture(params=fts_gym.ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    """Each registered env id in turn."""
    return request.param


@pytest.fixture
def make_env():
    """Factory ``make_env(env_id, **kwargs)`` that closes every env it made."""
    made: list[gym.Env] = []

    def _make(env_id: str, **kwargs) -> gym.Env:
        env = gym.make(env_id, **kwargs)
        made.append(env)
        return env

    yield _make
    for env in made:
        env.close()


def write_hyperparams_folder(folder: Path, entries: dict[str, dict[str, dict]]) -> Path:
    """``{env_id: {learner: entry}}`` as a folder of task hyperparameter files (``<Name>-v<k>.yml``)."""
    import yaml

    folder.mkdir(parents=True, exist_ok=True)
    for env_id, learners in entries.items():
        (folder / f"{env_id.split('/', 1)[1]}.yml").write_text(yaml.safe_dump(learners))
    return folder


def write_tiny_hyperparams(folder: Path, n_steps: int) -> Path:
    """Every task's committed PPO entry shrunk to 2 envs x ``n_steps`` steps per rollout, one epoch, as a folder."""
    import fts_gym
    from fts_gym.training.hyperparams import raw_hyperparams

    entries = {}
    for env_id in fts_gym.ENV_IDS:
        entry = raw_hyperparams(env_id, algo="ppo")
        entry.update(n_envs=2, n_steps=n_steps, batch_size=n_steps, n_epochs=1)
        entries[env_id] = {"ppo": entry}
    return write_hyperparams_folder(folder, entries)


def assert_infos_equal(a: dict, b: dict, where: str) -> None:
    """Two info dicts (a native vector env's and a reference's) hold the same keys, dtypes and bits."""
    assert set(a) == set(b), (where, sorted(set(a) ^ set(b)))
    for key in b:
        if key == "final_obs":
            for x, y in zip(a[key], b[key]):
                assert (x is None and y is None) or np.array_equal(x, y), (where, key)
        elif isinstance(b[key], dict):
            assert_infos_equal(a[key], b[key], f"{where}/{key}")
        else:
            assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key]), (
                where,
                key,
                a[key],
                b[key],
            )
