"""A small job-runner interface, so compare can fan out over local processes or a Ray cluster.

A backend implements :meth:`JobRunner.submit` (returning a
:class:`concurrent.futures.Future`) and :meth:`JobRunner.shutdown`; ``map``
and the context manager come for free. Jobs are top-level picklable functions
with picklable arguments, so any backend that can ship a function call to a
worker (a process pool, Ray, Dask, a batch queue) can run them.
:func:`make_runner` picks the backend for every command; the Ray one lives in
:mod:`fts_gym.training.ray_runner` (imported only when asked for).

Interrupts: leaving the context manager with an exception (Ctrl-C's
``KeyboardInterrupt`` among them) calls ``shutdown(wait=False)``, which for
:class:`LocalProcessRunner` cancels the queued jobs and terminates the workers
at once; what they had written atomically (finished checkpoints) stays. Workers
ignore SIGINT themselves, so a Ctrl-C sent to the whole process group (a
terminal does that) reaches only the parent, which then stops them.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any

#: The environment variables that size the thread pools of OpenMP, OpenBLAS and MKL.
THREAD_POOL_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def limit_thread_pools(environ: Any, threads: int) -> None:
    """Set :data:`THREAD_POOL_VARIABLES` in ``environ`` to ``threads`` unless the user set them.

    The worker processes are the parallelism: a BLAS library that starts a thread per core in
    each of them (scipy's L-BFGS-B and LPs in the minimum-time brackets) only makes the
    workers compete for the same cores.
    """
    for name in THREAD_POOL_VARIABLES:
        environ.setdefault(name, str(threads))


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
        limit_thread_pools(os.environ, 1)  # inherited by the workers, which start their libraries afresh
        self._pool = ProcessPoolExecutor(
            max_workers=max_workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
        )

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        return self._pool.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True) -> None:
        """Wait for the jobs (``wait``), or cancel the queued ones and terminate the workers now."""
        if wait:
            self._pool.shutdown(wait=True)
        else:
            self.terminate()

    def terminate(self, grace: float = 2.0) -> None:
        """Cancel queued jobs, SIGTERM every worker (SIGKILL after ``grace`` seconds) and release the pool.

        SIGINT is ignored meanwhile (in the main thread), so a second Ctrl-C
        cannot interrupt the cleanup and leave a half-stopped pool behind.
        """
        import threading

        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            workers = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for process in workers:
                if process.is_alive():
                    process.terminate()
            for process in workers:
                process.join(grace)
                if process.is_alive():
                    process.kill()
                    process.join(grace)
            self._pool.shutdown(wait=True)
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)


def _worker_init() -> None:
    """Worker initializer: ignore SIGINT (the parent stops the workers) and die with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()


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
