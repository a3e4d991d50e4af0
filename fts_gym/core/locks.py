"""An advisory lock on an output folder: one ``fts-gym`` run at a time writes a results folder.

Two runs writing the same folder (two ``fts-gym compare --out DIR``) would replace each
other's files half-way, or one would find the other's temporary files and crash. A run
holds :func:`folder_lock` on its folder for as long as it writes there: the lock is
``flock`` on the file :data:`LOCK_NAME` in the folder, which holds the holder's pid for
the message the second run prints. The kernel releases an ``flock`` when its holder
dies, however it dies (SIGKILL included), so a lock file left by a dead run is stale
by construction and the next run takes it over. The folder's file system must
support ``flock`` (local ones and NFS do); on a system without ``fcntl`` (Windows)
the lock is a no-op.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

#: Name of the lock file inside a locked folder (removed when the run ends).
LOCK_NAME = ".fts-gym.lock"


class FolderInUseError(ValueError):
    """Another live process holds the lock of the folder (:attr:`pid`, ``None`` when it wrote none yet)."""

    def __init__(self, folder: Path, pid: int | None, option: str) -> None:
        self.folder, self.pid = folder, pid
        holder = f"pid {pid}" if pid is not None else "a process that is starting"
        super().__init__(
            f"{option} {str(folder)!r} is in use by another fts-gym run ({holder}): "
            "wait for it to end, or write elsewhere"
        )


def _missing_parents(folder: Path) -> list[Path]:
    """``folder`` and its ancestors that do not exist yet, deepest first."""
    missing = []
    for path in (folder, *folder.parents):
        if os.path.lexists(path):
            break
        missing.append(path)
    return missing


def _holder(fd: int) -> int | None:
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 32).decode("ascii", "replace").strip()
    return int(text) if text.isdigit() else None


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike[str], option: str = "--out") -> Iterator[Path]:
    """Hold the advisory lock of ``folder`` (created if missing) for the body of the ``with``.

    A folder this call created and that is still empty at the end is removed again, so a
    run refused later by its own checks leaves nothing behind.

    Parameters
    ----------
    folder : path
        The output folder.
    option : str
        The option that named it, for the messages.

    Yields
    ------
    Path
        ``folder``.

    Raises
    ------
    FolderInUseError
        A live process holds the lock (the message names its pid and the folder).
    ValueError
        ``folder`` is not a directory or cannot be created.
    """
    path = Path(folder)
    created = _missing_parents(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        reason = "it is not a directory" if isinstance(exc, FileExistsError) else exc.strerror or exc
        raise ValueError(f"{option} {str(folder)!r} cannot be used as a folder: {reason}") from None
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no flock on this platform: no lock
        yield path
        return
    lock = path / LOCK_NAME
    fd = -1
    try:
        while True:
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise ValueError(
                    f"{option} {str(folder)!r}: cannot create {LOCK_NAME} ({exc.strerror})"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = _holder(fd)
                os.close(fd)
                fd = -1
                raise FolderInUseError(path, pid, option) from None
            # The holder before us may have removed the file between our open and our flock:
            # a lock on a removed file locks nothing, so start over on the file the path names now.
            try:
                same = os.stat(lock, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
            fd = -1
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield path
    finally:
        if fd >= 0:
            with contextlib.suppress(OSError):
                os.unlink(lock)  # while still holding it: a waiting run then finds a fresh file
            os.close(fd)
        for missing in created:
            try:
                missing.rmdir()  # only while empty
            except OSError:
                break
