"""The Ray backend of the job runner: ``--backend ray [--address ADDR]``.

Ray is an optional extra (``pip install fts_gym[distributed]``) and is imported
only when a :class:`RayRunner` is built, never by ``import fts_gym``.

Each job is one Ray task that asks for ``num_cpus`` CPUs (default 1) and runs
with as many torch / OpenMP threads, so the scheduler never puts more busy
threads on a node than it has CPUs. A task whose worker dies (killed, out of
memory, node lost) is retried by Ray up to ``max_retries`` times; an exception
raised by the job itself is not retried (it would fail again) and reaches the
driver through the job's future. The jobs of :mod:`fts_gym.training.compare`
write their run directories atomically and resume from their newest
checkpoint, so a retried job continues where the dead one left off; every job
has exactly one future, so the driver counts each job's result once, however
many attempts it took. The output folders must be paths every node sees (a
shared file system).
"""

from __future__ import annotations

import math
import os
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from typing import Any

from fts_gym.training.jobs import THREAD_POOL_VARIABLES, JobRunner

#: Seconds to wait for the cluster at ``--address`` to accept a connection before giving up: Ray's own
#: connect retries for minutes and, on an address nothing answers, for ever.
RAY_CONNECT_TIMEOUT = 10.0


class RayClusterUnreachable(ConnectionError, ValueError):
    """The Ray cluster an address names cannot be reached (a ``ValueError`` too: the address is bad input)."""


def _host_port(address: str) -> tuple[str, int]:
    """``(host, port)`` of ``host:port``, ``[ipv6]:port`` or ``ray://host:port``, else ``ValueError``."""
    text = address.removeprefix("ray://").rstrip("/")
    host, sep, port = text.rpartition(":")
    host = host.removeprefix("[").removesuffix("]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(
            f"address must be 'auto', HOST:PORT or ray://HOST:PORT (a port from 1 to 65535), got {address!r}"
        )
    return host, int(port)


def resolve_ray_address(address: str) -> tuple[str, int]:
    """``(host, port)`` of the cluster ``address`` names (``"auto"``: the one ``ray start`` runs on this node).

    Raises
    ------
    RayClusterUnreachable
        ``"auto"`` and no Ray cluster runs on this node.
    ValueError
        ``address`` is not ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``.
    """
    if address == "auto":
        try:  # Ray's own lookup (RAY_ADDRESS, then the address file ``ray start`` writes)
            from ray._private.services import canonicalize_bootstrap_address_or_die
        except ImportError as exc:  # pragma: no cover - a Ray release that moved it
            raise RayClusterUnreachable(f"cannot look up --address 'auto' with this Ray: {exc}") from None
        try:
            address = canonicalize_bootstrap_address_or_die("auto")
        except (ConnectionError, ValueError):
            raise RayClusterUnreachable(
                "no Ray cluster runs on this node for address 'auto' "
                "(start one with 'ray start --head', or give HOST:PORT)"
            ) from None
    return _host_port(address)


def check_ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """Raise unless the cluster at ``address`` accepts a TCP connection within ``timeout`` seconds.

    A cheap probe of the cluster's port (opened and closed at once) before ``ray.init``,
    which would otherwise retry for minutes (for ever on an address nothing answers).

    Raises
    ------
    RayClusterUnreachable
        Nothing accepts a connection at ``address`` within ``timeout`` (the message names it).
    ValueError
        ``address`` is malformed.
    """
    host, port = resolve_ray_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except TimeoutError:
        raise RayClusterUnreachable(
            f"no Ray cluster answered at address {address!r} ({host}:{port}) within {timeout:g} s"
        ) from None
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise RayClusterUnreachable(
            f"cannot reach a Ray cluster at address {address!r} ({host}:{port}): {reason}"
        ) from None


def _run_job(
    fn: Callable[..., Any], threads: int, args: tuple[Any, ...], kwargs: dict[str, Any]
) -> Any:  # pragma: no cover - runs in a Ray worker
    """Body of every Ray task: cap the worker's thread pools at ``threads``, then call ``fn``."""
    for name in THREAD_POOL_VARIABLES:
        os.environ[name] = str(threads)
    if "torch" in sys.modules:  # a job that needs torch imports it and sets its own threads too
        sys.modules["torch"].set_num_threads(threads)
    return fn(*args, **kwargs)


class RayRunner(JobRunner):
    """Run jobs as Ray tasks on a local Ray instance or a cluster.

    Parameters
    ----------
    address : str, optional
        Cluster to connect to (``"auto"``: the one ``ray start`` runs on this
        node; ``"ray://host:10001"``: a remote one). ``None`` starts a new local
        Ray instance on this machine (even when ``ray start`` runs one: pass ``"auto"`` for that). When Ray is already initialized in this
        process (e.g. by a test), that instance is used and ``address`` is ignored.
    num_cpus : int
        CPUs reserved per job, and the torch / OpenMP threads it runs with.
    max_retries : int
        Attempts after the first for a job whose worker dies.
    progress : bool, optional
        Show a progress bar (jobs done, running, failed, ETA) on stderr while
        :meth:`as_completed` waits; default: when stderr is a terminal.

    Raises
    ------
    ImportError
        Ray is not installed.
    RayClusterUnreachable
        Nothing answers at ``address`` within :data:`RAY_CONNECT_TIMEOUT` seconds.
    ValueError
        ``num_cpus``, ``max_retries`` or ``address`` is out of range.
    """

    def __init__(
        self,
        address: str | None = None,
        num_cpus: int = 1,
        max_retries: int = 3,
        progress: bool | None = None,
    ) -> None:
        for name, value, low in (("num_cpus", num_cpus, 1), ("max_retries", max_retries, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if address is not None and (not isinstance(address, str) or not address.strip()):
            raise ValueError(
                f"address must be a non-empty string like 'auto' or 'ray://host:10001', got {address!r}"
            )
        try:
            import ray
        except ImportError as exc:
            raise ImportError(
                "the Ray backend needs ray: pip install 'fts_gym[distributed]' (or 'ray[default]')"
            ) from exc
        self._ray = ray
        self.num_cpus, self.max_retries = num_cpus, max_retries
        self.progress = sys.stderr.isatty() if progress is None else progress
        self._owns = not ray.is_initialized()
        if self._owns:
            if address is None:
                ray.init(address="local", include_dashboard=False, log_to_driver=True)
            else:
                check_ray_address(address)
                try:
                    ray.init(address=address, log_to_driver=True)
                except ConnectionError as exc:
                    raise RayClusterUnreachable(
                        f"cannot connect to the Ray cluster at address {address!r}: {exc}"
                    ) from None
        self._task = ray.remote(_run_job).options(
            num_cpus=num_cpus, max_retries=max_retries, retry_exceptions=False
        )
        self._refs: dict[Future[Any], Any] = {}

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        ref = self._task.remote(fn, self.num_cpus, args, kwargs)
        future: Future[Any] = ref.future()
        self._refs[future] = ref
        return future

    def slots(self) -> int:
        """Jobs the cluster can run at once (its CPUs divided by ``num_cpus``; at least 1)."""
        cpus = float(self._ray.cluster_resources().get("CPU", 0.0))
        return max(1, math.floor(cpus / self.num_cpus))

    def as_completed(self, futures: Iterable[Future[Any]]) -> Iterator[Future[Any]]:
        """Futures in completion order, with a progress bar on the driver when :attr:`progress` is set."""
        pending = set(futures)
        bar = JobProgress(len(pending), self.slots()) if self.progress else None
        try:
            while pending:
                done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                for future in done:
                    if bar is not None:
                        bar.finished(failed=future.exception() is not None, pending=len(pending))
                    yield future
                if bar is not None and not done:
                    bar.refresh(len(pending))
        finally:
            if bar is not None:
                bar.close()

    def shutdown(self, wait: bool = True) -> None:
        """Wait for the jobs (``wait``), or cancel the unfinished ones now; disconnect from a Ray we started."""
        ray = self._ray
        if not ray.is_initialized():
            return
        unfinished = [ref for future, ref in self._refs.items() if not future.done()]
        if wait and unfinished:
            ray.wait(unfinished, num_returns=len(unfinished))
        elif not wait:
            for ref in unfinished:
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - already finished or its worker is gone
                    pass
        self._refs.clear()
        if self._owns:
            ray.shutdown()


class JobProgress:
    """A tqdm bar of a set of jobs: done (the bar), running, queued and failed, and tqdm's ETA.

    ``running`` is the number of unfinished jobs the cluster has slots for
    (``min(unfinished, slots)``), the rest are ``queued``.

    Parameters
    ----------
    total : int
        Number of jobs.
    slots : int
        Jobs the cluster runs at once.
    """

    def __init__(self, total: int, slots: int) -> None:
        from tqdm import tqdm

        self.slots, self.failed, self.started = slots, 0, time.perf_counter()
        self._bar = tqdm(total=total, unit="job", desc="jobs", file=sys.stderr, dynamic_ncols=True)
        self.refresh(total)

    def refresh(self, pending: int) -> None:
        """Update the running / queued / failed counts."""
        running = min(pending, self.slots)
        self._bar.set_postfix(running=running, queued=pending - running, failed=self.failed, refresh=True)

    def finished(self, failed: bool, pending: int) -> None:
        """Count one finished job (``failed``: it raised)."""
        self.failed += int(failed)
        running = min(pending, self.slots)
        self._bar.set_postfix(running=running, queued=pending - running, failed=self.failed, refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        """Close the bar."""
        self._bar.close()
