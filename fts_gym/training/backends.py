"""Choosing a job runner: the ``--jobs``, ``--backend`` and ``--address`` of every command that runs many jobs."""

from __future__ import annotations

from fts_gym.training.jobs import JobRunner, LocalProcessRunner, SerialRunner
from fts_gym.training.ray_runner import RayRunner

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
