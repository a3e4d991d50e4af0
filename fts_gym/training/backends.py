"""Choosing a job runner: the ``--jobs``, ``--backend`` and ``--address`` of every command that runs many jobs."""

from __future__ import annotations

from fts_gym.training.jobs import JobRunner, LocalProcessRunner, SerialRunner
from fts_gym.training.ray_runner import RAY_CONNECT_TIMEOUT, RayRunner, check_ray_address

#: Values of ``backend`` (``--backend``) accepted by :func:`make_runner`.
BACKENDS = ("local", "ray")


def make_runner(jobs: int, backend: str = "local", address: str | None = None) -> JobRunner:
    """The runner of every command that runs many jobs (``--jobs``, ``--backend``, ``--address``).

    Parameters
    ----------
    jobs : int
        Local worker processes: :class:`SerialRunner` for 1, else
        :class:`LocalProcessRunner`. With ``backend="ray"`` it must stay 1:
        the cluster's CPUs set the parallelism there.
    backend : {"local", "ray"}
        ``"ray"``: :class:`~fts_gym.training.ray_runner.RayRunner` (needs the
        ``distributed`` extra; ray is imported only then).
    address : str, optional
        Ray cluster address (``"auto"``, ``"ray://host:10001"``); only with
        ``backend="ray"``, where ``None`` starts a local Ray instance.

    Raises
    ------
    ValueError
        An argument is out of range or they do not fit together.
    """
    check_backend(jobs, backend, address)
    if backend == "ray":
        return RayRunner(address=address)
    return SerialRunner() if jobs == 1 else LocalProcessRunner(jobs)


def check_backend(jobs: int, backend: str = "local", address: str | None = None) -> None:
    """Check the arguments of :func:`make_runner` without starting anything.

    Raises
    ------
    ValueError
        An argument is out of range or they do not fit together (the message names it).
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "ray" and jobs != 1:
        raise ValueError(
            f"jobs is the size of the local pool; with backend 'ray' the cluster's CPUs set the "
            f"parallelism, so leave jobs at 1, got {jobs!r}"
        )
    if backend != "ray" and address is not None:
        raise ValueError(
            f"address is for backend 'ray' only, got address={address!r} with backend {backend!r}"
        )


def check_cluster(
    backend: str = "local", address: str | None = None, timeout: float = RAY_CONNECT_TIMEOUT
) -> None:
    """Check that the Ray backend can start: ray is installed and the cluster at ``address`` answers.

    Called before any work (the CLI's checking step), so that an unreachable cluster is one
    line within ``timeout`` seconds instead of a hang inside the run. Does nothing for the local backend.

    Raises
    ------
    ValueError
        Ray is not installed, ``address`` is malformed, or nothing accepts a connection there
        within ``timeout`` seconds (:class:`~fts_gym.training.ray_runner.RayClusterUnreachable`).
    """
    if backend != "ray":
        return
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise ValueError("backend 'ray' needs ray: pip install 'fts_gym[distributed]' (or 'ray[default]')")
    if address is not None:
        check_ray_address(address, timeout)
