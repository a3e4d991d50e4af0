"""A small job-runner interface, so compare can fan out over local processes now and a cluster later.

A backend implements :meth:`JobRunner.submit` (returning a
:class:`concurrent.futures.Future`) and :meth:`JobRunner.shutdown`; ``map``
and the context manager come for free. Jobs are top-level picklable functions
with picklable arguments, so any backend that can ship a function call to a
worker (a process pool, Ray, Dask, a batch queue) can run them.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import signal
import sys
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any


class JobRunner(ABC):
    """Run independent jobs; results come back as futures."""

    @abstractmethod
    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        """Schedule ``fn(*args, **kwargs)`` and return its future."""

    def map(self, fn: Callable[..., Any], items: Iterable[Any]) -> list[Any]:
        """``[fn(item) for item in items]`` run through :meth:`submit`, results in input order."""
        futures = [self.submit(fn, item) for item in items]
        return [f.result() for f in futures]

    def as_completed(self, futures: Iterable[Future[Any]]) -> Iterator[Future[Any]]:
        """Futures in completion order."""
        return as_completed(list(futures))

    def shutdown(self, wait: bool = True) -> None:
        """Release the workers."""

    def __enter__(self) -> JobRunner:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.shutdown(wait=exc[0] is None)


class SerialRunner(JobRunner):
    """Run each job in the calling process at submit time (``--jobs 1``; easiest to debug)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        future: Future[Any] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
            if isinstance(exc, KeyboardInterrupt):
                raise
            future.set_exception(exc)
        return future


class LocalProcessRunner(JobRunner):
    """Run jobs on ``max_workers`` local processes (``spawn`` start method: no inherited torch threads or locks).

    Parameters
    ----------
    max_workers : int
        Number of worker processes (>= 1).
    """

    def __init__(self, max_workers: int) -> None:
        if isinstance(max_workers, bool) or not isinstance(max_workers, int) or max_workers < 1:
            raise ValueError(f"max_workers must be an integer >= 1, got {max_workers!r}")
        self.max_workers = max_workers
        self._pool = ProcessPoolExecutor(
            max_workers=max_workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_die_with_parent,
        )

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        return self._pool.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=not wait)


def _die_with_parent() -> None:
    """Worker initializer: on Linux, ask the kernel to SIGTERM the worker when its parent dies.

    Without it, killing ``fts-gym compare`` (SIGTERM, SIGKILL) would leave its workers
    training on; Ctrl-C already reaches them through the process group.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):
            pass


def make_runner(jobs: int) -> JobRunner:
    """:class:`SerialRunner` for ``jobs == 1``, else :class:`LocalProcessRunner` with ``jobs`` workers."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    return SerialRunner() if jobs == 1 else LocalProcessRunner(jobs)
