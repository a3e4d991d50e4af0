"""Crash-safe file writes and the one JSON conversion every writer uses.

Writes go to a temporary file beside the target, are fsynced, then moved over
it with ``os.replace``: a reader (or a resumed run after ``SIGKILL``) sees
either the old file or the complete new one, never a half-written file.

:func:`json_ready` turns results (NumPy scalars and arrays, tuples, paths,
non-finite floats) into plain JSON values; :func:`atomic_write_json` writes
through it. This module sits below everything else in fts_gym (it imports
only the standard library, and NumPy inside :func:`json_ready`).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path.

    Parameters
    ----------
    path : path-like
        Target file; its directory is created if needed.
    data : bytes
        The full content.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        # mkstemp creates 0600; a result file gets the mode any other new file would get.
        os.fchmod(fd, _new_file_mode(target))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
        fsync_dir(target.parent)  # make the rename itself durable
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(
    path: str | os.PathLike[str],
    value: Any,
    *,
    sort_keys: bool = True,
    null_nonfinite: bool = False,
    compact: bool = False,
) -> Path:
    """Write ``json_ready(value)`` as indented JSON (2 spaces, final newline) to ``path`` atomically.

    Parameters
    ----------
    path : path-like
        Target file.
    value : object
        Anything :func:`json_ready` turns into JSON values.
    sort_keys : bool
        Sort the keys of every object.
    null_nonfinite : bool
        Write NaN and +-inf as ``null`` (strict JSON, for result files read by
        other tools); with ``False`` they are written as Python's ``json`` does
        (``NaN``, ``Infinity``), which it reads back as floats (run state files).
    compact : bool
        One line without spaces instead of indented (large result files tracked in git,
        such as ``comparison.json`` with its learning curves: 1.8 MB instead of 3.2 MB).
    """
    text = json.dumps(
        json_ready(value, null_nonfinite=null_nonfinite),
        indent=None if compact else 2,
        separators=(",", ":") if compact else None,
        sort_keys=sort_keys,
        allow_nan=not null_nonfinite,
    )
    return atomic_write_text(path, text + "\n")


def fsync_dir(path: str | os.PathLike[str]) -> None:
    """Flush a directory entry (after a rename) to disk where the OS allows it."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def json_ready(value: Any, *, null_nonfinite: bool = True) -> Any:
    """A copy of ``value`` built from plain JSON types only.

    Parameters
    ----------
    value : object
        Nested mappings, lists, tuples, NumPy arrays and scalars, paths, numbers.
    null_nonfinite : bool
        Replace NaN and +-inf by ``None`` (JSON ``null``); with ``False`` they
        stay Python floats.

    Returns
    -------
    object
        Mappings become dicts with ``str`` keys; lists, tuples and arrays become
        lists; NumPy booleans, integers and floats become ``bool``, ``int`` and
        ``float``; paths become strings. Other values (``str``, ``None``, ...)
        are returned as they are, so ``json.dumps`` still refuses an object it
        cannot write.

    Examples
    --------
    >>> import numpy as np
    >>> json_ready({"a": np.float64("nan"), 1: (np.int64(2), np.array([True]))})
    {'a': None, '1': [2, [True]]}
    """
    import numpy as np

    if isinstance(value, Mapping):
        return {str(k): json_ready(v, null_nonfinite=null_nonfinite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v, null_nonfinite=null_nonfinite) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist(), null_nonfinite=null_nonfinite)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return None if null_nonfinite and not math.isfinite(number) else number
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def _new_file_mode(target: Path) -> int:
    """Mode of an existing ``target``, else ``0o666`` less the process umask (what ``open`` would give)."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def remove_stale_tmp(directory: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporary files ``.<name>.*.tmp`` that an interrupted atomic write left in ``directory``.

    Call it only on a directory this process writes alone (a run directory, a
    results directory at the start of a run). Returns the removed paths.
    """
    removed = []
    root = Path(directory)
    if root.is_dir():
        for path in root.glob(".*.tmp"):
            if path.is_file():
                path.unlink(missing_ok=True)
                removed.append(path)
    return removed


def check_writable_dir(
    path: str | os.PathLike[str], what: str = "output directory", files: Sequence[str] = ()
) -> Path:
    """Check, before any work, that ``path`` is or can become a directory this process can write in.

    Nothing is created: the nearest existing ancestor must be a directory in
    which a temporary file can be made (this catches read-only mounts and
    pseudo file systems such as ``/proc`` even for root). ``files`` are the names the
    command will write there: none may be a directory or a symbolic link (a dangling
    one included), so that nothing fails after the work is done.

    Raises
    ------
    ValueError
        ``path`` (or an ancestor) is a file, the directory cannot be written, or an
        output file's place is taken; the message names ``what`` and quotes the path.
    """
    target = Path(path)
    if target.is_symlink() and not target.exists():
        raise ValueError(f"{what} {str(path)!r} is a dangling symbolic link")
    if target.exists() and not target.is_dir():
        raise ValueError(f"{what} {str(path)!r} is an existing file, not a directory")
    for name in files:
        place = target / name
        if place.is_symlink():
            raise ValueError(
                f"{what} {str(path)!r}: {name!r} is a symbolic link; remove it or choose another folder"
            )
        if place.is_dir():
            raise ValueError(f"{what} {str(path)!r}: {name!r} is a directory where an output file goes")
    ancestor = target.absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"{what} {str(path)!r} lies under {str(ancestor)!r}, which is a file")
    try:
        with tempfile.TemporaryFile(dir=ancestor):
            pass
    except OSError as exc:
        raise ValueError(
            f"{what} {str(path)!r} cannot be written: {str(ancestor)!r}: {exc.strerror}"
        ) from None
    return target


def check_writable_file(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """Like :func:`check_writable_dir` for a file to be (over)written: ``path`` must not be a directory."""
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a directory, not a file")
    check_writable_dir(target.parent, what=f"directory of {what}")
    return target


# ---------------------------------------------------------------------- bounded reads
#: Largest YAML file read (a hyperparameter file is a few kB).
MAX_YAML_BYTES = 1 << 20
#: Deepest nesting of YAML collections.
MAX_YAML_DEPTH = 64
#: Most aliases (``*name``) in one YAML file.
MAX_YAML_ALIASES = 256
#: Most nodes of a YAML document with every alias expanded (a billion-laughs file has 10**9).
MAX_YAML_NODES = 200_000


def read_bounded_bytes(path: str | os.PathLike[str], limit: int, what: str = "file") -> bytes:
    """The content of ``path``, refused if it is larger than ``limit`` bytes.

    At most ``limit + 1`` bytes are read, whatever the file's size (also a
    FIFO or a device: nothing is trusted from ``stat``).

    Raises
    ------
    ValueError
        The file is larger than ``limit`` bytes (naming ``what`` and the path).
    OSError
        The file cannot be read.
    """
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"{what} {str(path)!r} is larger than {limit} bytes; refused")
    return data


def load_yaml_bounded(path: str | os.PathLike[str], what: str = "YAML file") -> Any:
    """Parse the YAML file ``path`` with PyYAML's safe loader, within the limits above.

    The limits are :data:`MAX_YAML_BYTES` (file size), :data:`MAX_YAML_DEPTH`
    (nesting), :data:`MAX_YAML_ALIASES` (aliases) and :data:`MAX_YAML_NODES`
    (nodes with every alias expanded, which bounds anything that later walks
    or serializes the result).

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is, for messages (``"hyperparameter file"``).

    Returns
    -------
    object
        The document (``None`` for an empty file).

    Raises
    ------
    ValueError
        One line: a limit passed, the file is not UTF-8, or a syntax error as
        ``<what> '<path>':<line>:<column>: <problem>``.
    """
    import yaml

    data = read_bounded_bytes(path, MAX_YAML_BYTES, what)
    where = f"{what} {str(path)!r}"
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{where} is not UTF-8 text (byte {exc.start})") from None

    class _BoundedLoader(yaml.SafeLoader):
        depth = 0
        aliases = 0

        def compose_node(self, parent: Any, index: Any) -> Any:
            if self.check_event(yaml.AliasEvent):
                self.aliases += 1
                if self.aliases > MAX_YAML_ALIASES:
                    raise _limit(self, f"more than {MAX_YAML_ALIASES} aliases")
            self.depth += 1
            try:
                if self.depth > MAX_YAML_DEPTH:
                    raise _limit(self, f"nested deeper than {MAX_YAML_DEPTH} levels")
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

    def _limit(loader: Any, problem: str) -> ValueError:
        mark = loader.peek_event().start_mark
        return ValueError(f"{where}:{mark.line + 1}:{mark.column + 1}: {problem}; refused")

    loader = _BoundedLoader(text)
    try:
        node = loader.get_single_node()
        if node is not None:
            _check_expanded_size(node, where)
            return loader.construct_document(node)
        return None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = " ".join(str(exc.problem or exc.context or "invalid YAML").split())
        position = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        raise ValueError(f"{where}{position}: invalid YAML: {problem}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{where}: invalid YAML: {' '.join(str(exc).split())[:200]}") from None
    finally:
        loader.dispose()


def _check_expanded_size(root: Any, where: str) -> None:
    """Refuse a composed YAML graph with more than :data:`MAX_YAML_NODES` nodes once aliases are expanded."""
    sizes: dict[int, int] = {}
    # Iterative post-order walk: children of collections first, each distinct node once.
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        if id(node) in sizes:
            continue
        value = node.value
        children: list[Any] = []
        if isinstance(value, list):
            for item in value:
                children.extend(item if isinstance(item, tuple) else (item,))
        if not done:
            stack.append((node, True))
            stack.extend((child, False) for child in children if id(child) not in sizes)
            continue
        total = 1 + sum(sizes.get(id(child), 0) for child in children)
        sizes[id(node)] = total
        if total > MAX_YAML_NODES:
            mark = node.start_mark
            raise ValueError(
                f"{where}:{mark.line + 1}:{mark.column + 1}: more than {MAX_YAML_NODES} nodes "
                f"once its aliases are expanded; refused"
            )
