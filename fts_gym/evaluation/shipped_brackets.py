"""The protocol's minimum-time brackets and oracle input sequences, shipped as package data and keyed.

The oracle rows of ``fts-gym compare`` replay, per episode, the input sequence of the
minimum-time program from that episode's start (:func:`fts_gym.optimal.minimum_time`); the
unicycle's direct shooting alone takes tens of seconds for the protocol's 100 starts. Those
programs depend only on the task, so their results for the protocol's starts ship with the
package, one pair of files per task, named by the id without its namespace:

``fts_gym/data/brackets/<Name-vK>.json``
    The key (:func:`bracket_key`), the digest of the protocol's starts, and per episode its
    seed, initial state, ``lower``, ``upper``, ``method``, ``dt``, ``diagnostics`` and the
    number of input rows.
``fts_gym/data/brackets/<Name-vK>.npz``
    The input sequences, one float64 array ``actions`` of all episodes' rows (each sequence
    without the trailing repeats of its last row, which the replay repeats anyway; they are
    restored on reading, so the :class:`~fts_gym.optimal.MinimumTime` read back equals the
    computed one bit for bit). Its SHA-256 is in the JSON file.

**The key** is what a bracket is computed from: the protocol version
(:data:`~fts_gym.evaluation.environments.PROTOCOL`), the env id, the env's constructor
parameters (defaults and the ``gym.make`` keywords, :func:`env_parameters`), the episode
length in steps (the bracket's horizon), and the SHA-256 of the bracket's code
(:func:`bracket_code_files`: the module of the task record's ``minimum_time``, the module of
its env class, and the :mod:`fts_gym.optimal` and :mod:`fts_gym.controllers` modules they
import). A file is used for an env only when its key equals the env's key, and an episode
only when its seed and initial state are exactly the episode's; anything else is computed
(:func:`fts_gym.evaluation.limits.bracket_episodes`), so a stale file is never used.
Whether a task's file is current (its key and the digest of the protocol's 100 starts) is
:func:`fts_gym.evaluation.protocol.shipped_brackets_status`; ``python tools/ship_brackets.py``
recomputes every task's brackets, compares them with the shipped files and rewrites the
files that differ.

The data is read as data: JSON within :data:`MAX_JSON_BYTES`, the npz within
:data:`MAX_NPZ_BYTES` with ``allow_pickle=False``, and its digest checked first.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import inspect
import io
import json
import os
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.data import data_path
from fts_gym.core.io import atomic_write_bytes, atomic_write_text, json_ready, read_bounded_bytes
from fts_gym.envs.registry import TaskRecord, get_task, task_of
from fts_gym.evaluation.environments import PROTOCOL
from fts_gym.optimal import MinimumTime

__all__ = [
    "BRACKETS_FOLDER",
    "FORMAT",
    "ShippedBracket",
    "ShippedBrackets",
    "bracket_code_files",
    "bracket_key",
    "brackets_dir",
    "env_parameters",
    "identical",
    "matching",
    "read_shipped",
    "shipped_brackets",
    "shipped_files",
    "starts_digest",
    "write_shipped",
]

#: Folder of the shipped files inside ``fts_gym/data``.
BRACKETS_FOLDER = "brackets"
#: Version of the file layout.
FORMAT = 1
#: Largest JSON file read.
MAX_JSON_BYTES = 8 << 20
#: Largest npz file read.
MAX_NPZ_BYTES = 32 << 20
#: Packages whose modules, when the bracket's modules import them, are part of its code digest.
CODE_PACKAGES = ("fts_gym.optimal", "fts_gym.controllers")
#: Constructor arguments that do not change a bracket.
IGNORED_PARAMETERS = frozenset({"self", "render_mode"})
#: Date of every member of a written npz (a fixed one: the same data gives the same bytes).
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class ShippedBracket:
    """The bracket of one protocol start, as shipped.

    Attributes
    ----------
    episode, seed : int
        Episode index and its reset seed.
    initial_state : tuple of float
        The physical start.
    result : MinimumTime
        The bracket and its input sequence.
    """

    episode: int
    seed: int
    initial_state: tuple[float, ...]
    result: MinimumTime


@dataclass(frozen=True)
class ShippedBrackets:
    """One task's shipped file: its key, the digest of the starts it covers, and the brackets."""

    env_id: str
    key: Mapping[str, Any]
    starts_sha256: str
    episodes: tuple[ShippedBracket, ...]

    def by_seed(self) -> dict[int, ShippedBracket]:
        """``{seed: ShippedBracket}``."""
        return {b.seed: b for b in self.episodes}


# ---------------------------------------------------------------------- the key
def brackets_dir() -> Path:
    """``fts_gym/data/brackets`` of the installed package."""
    return data_path(BRACKETS_FOLDER)


def shipped_files(env_id: str, root: str | os.PathLike[str] | None = None) -> tuple[Path, Path]:
    """``(<root>/<Name-vK>.json, <root>/<Name-vK>.npz)`` of a task (default root :func:`brackets_dir`)."""
    folder = Path(root) if root is not None else brackets_dir()
    name = get_task(env_id).short_name
    return folder / f"{name}.json", folder / f"{name}.npz"


def starts_digest(states: Any) -> str:
    """SHA-256 (hex) of the float64 bytes (C order, little-endian) of an array of initial states."""
    array = np.ascontiguousarray(np.asarray(states, dtype=np.float64), dtype="<f8")
    return hashlib.sha256(array.tobytes()).hexdigest()


def _plain(value: Any) -> Any:
    """``value`` as plain JSON data; an object JSON cannot hold becomes ``{"repr": repr(value)}``."""
    ready = json_ready(value, null_nonfinite=False)
    try:
        json.dumps(ready, allow_nan=True)
    except (TypeError, ValueError):
        return {"repr": repr(value)}
    return ready


def env_parameters(env: Any) -> dict[str, Any]:
    """The constructor parameters of an env made by ``gym.make``: the defaults, then its ``spec.kwargs``.

    ``render_mode`` is left out (it changes no bracket). Values JSON cannot hold are kept as
    their ``repr`` (an object whose ``repr`` changes from run to run then never matches a
    shipped file, and its brackets are computed).
    """
    base = env.unwrapped
    signature = inspect.signature(type(base).__init__)
    values: dict[str, Any] = {
        name: p.default
        for name, p in signature.parameters.items()
        if name not in IGNORED_PARAMETERS
        and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        and p.default is not p.empty
    }
    spec = getattr(env, "spec", None) or getattr(base, "spec", None)
    values.update(
        {k: v for k, v in dict(getattr(spec, "kwargs", None) or {}).items() if k not in IGNORED_PARAMETERS}
    )
    return {name: _plain(values[name]) for name in sorted(values)}


def _package_root() -> Path:
    """The folder that holds the ``fts_gym`` package (the checkout, or ``site-packages``)."""
    return Path(__file__).resolve().parents[2]


def _module_path(name: str) -> Path | None:
    """The source file of package module ``name`` (``a/b.py`` or ``a/b/__init__.py``), without importing it."""
    base = _package_root().joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _imported_modules(name: str, path: Path) -> set[str]:
    """The ``fts_gym`` modules ``path`` (module ``name``) imports at its top level or anywhere inside."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            found.add(module)
            found.update(
                f"{module}.{alias.name}" for alias in node.names
            )  # submodules named in a from-import
    return {m for m in found if m.startswith("fts_gym.") and _module_path(m) is not None}


def bracket_code_files(record: TaskRecord) -> tuple[str, ...]:
    """The source files of a task's bracket, relative to the package's parent folder, sorted.

    The module that defines ``record.minimum_time``, the module of ``record.env_class`` (the
    plant the bracket is computed on), and every module of :data:`CODE_PACKAGES` they import,
    directly or through each other.
    """
    if record.minimum_time is None:
        raise ValueError(f"{record.id} has no minimum-time bracket")
    bracket: Any = record.minimum_time
    while isinstance(bracket, functools.partial):  # the module of the function a partial wraps
        bracket = bracket.func
    roots = {getattr(bracket, "__module__", None) or "", record.env_class.__module__} - {""}
    return _code_files(tuple(sorted(roots)))


@functools.cache
def _code_files(roots: tuple[str, ...]) -> tuple[str, ...]:
    """:func:`bracket_code_files` of the root modules (once per process: the code it has imported)."""
    seen: dict[str, Path] = {}
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = _module_path(name)
        if path is None:
            continue
        seen[name] = path
        todo += sorted(
            m for m in _imported_modules(name, path) if m.startswith(CODE_PACKAGES) and m not in seen
        )
    return tuple(sorted(p.relative_to(_package_root()).as_posix() for p in seen.values()))


@functools.cache
def _code_sha256(files: tuple[str, ...]) -> str:
    digest = hashlib.sha256()
    for rel in files:
        text = (_package_root() / rel).read_bytes().replace(b"\r\n", b"\n")
        digest.update(rel.encode("utf-8") + b"\0" + text + b"\0")
    return digest.hexdigest()


def bracket_key(env: Any) -> dict[str, Any]:
    """What the brackets of ``env`` (made by ``gym.make``) are computed from; see the module docstring.

    Returns
    -------
    dict
        ``protocol``, ``env_id``, ``env_parameters``, ``horizon_steps``, ``code_sha256`` and
        ``code_files``.
    """
    record = task_of(env.unwrapped)
    spec = getattr(env, "spec", None)
    steps = getattr(spec, "max_episode_steps", None) or record.max_episode_steps
    files = bracket_code_files(record)
    return {
        "protocol": PROTOCOL,
        "env_id": record.id,
        "env_parameters": env_parameters(env),
        "horizon_steps": int(steps),
        "code_sha256": _code_sha256(files),
        "code_files": list(files),
    }


# ---------------------------------------------------------------------- files
def _trimmed(actions: np.ndarray) -> np.ndarray:
    """``actions`` without the trailing rows equal to its last row (the first of them kept)."""
    k = len(actions)
    last = actions[-1].tobytes()
    while k > 1 and actions[k - 2].tobytes() == last:  # bitwise: -0.0 is not 0.0
        k -= 1
    return actions[:k]


def _npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """An npz archive of ``arrays`` whose bytes depend on the arrays only (fixed member dates)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, member.getvalue(), compresslevel=9)
    return buffer.getvalue()


def _document_text(document: Mapping[str, Any]) -> str:
    """The JSON text of a shipped file: the header indented, one line per episode (short diffs)."""
    head = {k: v for k, v in document.items() if k != "episodes"}
    lines = [json.dumps(e, allow_nan=True) for e in document["episodes"]]
    return (
        json.dumps(head, indent=1, allow_nan=True)[: -len("\n}")]
        + ',\n "episodes": [\n  '
        + ",\n  ".join(lines)
        + "\n ]\n}\n"
    )


def write_shipped(
    env: Any,
    entries: Iterable[tuple[int, int, Sequence[float], MinimumTime]],
    starts_sha256: str,
    root: str | os.PathLike[str] | None = None,
) -> tuple[Path, Path]:
    """Write a task's pair of files for ``env`` (its key) from ``(episode, seed, initial_state, result)`` entries.

    Returns
    -------
    (json_path, npz_path)
    """
    key = bracket_key(env)
    rows, episodes = [], []
    for episode, seed, x0, result in entries:
        actions = np.asarray(result.actions, dtype=np.float64)
        kept = _trimmed(actions)
        rows.append(kept)
        episodes.append(
            {
                "episode": int(episode),
                "seed": int(seed),
                "initial_state": [float(v) for v in x0],
                "lower": float(result.lower),
                "upper": float(result.upper),
                "method": result.method,
                "dt": float(result.dt),
                "diagnostics": _plain(dict(result.diagnostics)),
                "steps": int(actions.shape[0]),
                "rows": int(kept.shape[0]),
                "action_dim": int(actions.shape[1]),
            }
        )
    widths = {e["action_dim"] for e in episodes}
    if len(widths) > 1:
        raise ValueError(f"{key['env_id']}: input sequences of different widths {sorted(widths)}")
    width = widths.pop() if widths else 0
    npz = _npz_bytes({"actions": np.concatenate(rows) if rows else np.zeros((0, width))})
    document = {
        "format": FORMAT,
        "env_id": key["env_id"],
        "key": key,
        "starts_sha256": starts_sha256,
        "actions_sha256": hashlib.sha256(npz).hexdigest(),
        "episodes": episodes,
    }
    json_path, npz_path = shipped_files(key["env_id"], root)
    atomic_write_bytes(npz_path, npz)
    atomic_write_text(json_path, _document_text(document))
    return json_path, npz_path


def read_shipped(env_id: str, root: str | os.PathLike[str] | None = None) -> ShippedBrackets | None:
    """A task's shipped file (``None`` if it has none).

    Raises
    ------
    ValueError
        A file that is too large, does not parse, is for another env, or whose npz does not
        match its digest or its episodes (the message names the file).
    """
    json_path, npz_path = shipped_files(env_id, root)
    if not json_path.exists():
        return None
    where = str(json_path)
    try:
        document = json.loads(read_bounded_bytes(json_path, MAX_JSON_BYTES, "brackets file"))
        if not isinstance(document, dict) or document.get("format") != FORMAT:
            raise ValueError(f"format must be {FORMAT}")
        if document.get("env_id") != get_task(env_id).id:
            raise ValueError(f"it is for {document.get('env_id')!r}, not {get_task(env_id).id!r}")
        data = read_bounded_bytes(npz_path, MAX_NPZ_BYTES, "brackets file")
        if hashlib.sha256(data).hexdigest() != document.get("actions_sha256"):
            raise ValueError(f"{npz_path.name} does not match its digest")
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            actions = np.array(archive["actions"], dtype=np.float64)
        episodes, start = [], 0
        for entry in document["episodes"]:
            kept = actions[start : start + int(entry["rows"])]
            start += int(entry["rows"])
            steps = int(entry["steps"])
            if kept.shape[0] != int(entry["rows"]) or not 1 <= kept.shape[0] <= steps:
                raise ValueError(
                    f"episode {entry['episode']}: {kept.shape[0]} rows, {entry['rows']} expected"
                )
            full = np.concatenate([kept, np.repeat(kept[-1:], steps - kept.shape[0], axis=0)])
            result = MinimumTime(
                lower=float(entry["lower"]),
                upper=float(entry["upper"]),
                actions=full,
                dt=float(entry["dt"]),
                method=str(entry["method"]),
                diagnostics=dict(entry["diagnostics"]),
            )
            state = tuple(float(v) for v in entry["initial_state"])
            episodes.append(ShippedBracket(int(entry["episode"]), int(entry["seed"]), state, result))
        if start != actions.shape[0]:
            raise ValueError(f"{npz_path.name} holds {actions.shape[0]} rows, the episodes {start}")
        return ShippedBrackets(
            document["env_id"], document["key"], str(document["starts_sha256"]), tuple(episodes)
        )
    except (KeyError, TypeError, ValueError, OSError, zipfile.BadZipFile) as exc:
        raise ValueError(f"brackets file {where}: {exc}") from None


def shipped_brackets(
    env: Any, root: str | os.PathLike[str] | None = None
) -> tuple[dict[int, ShippedBracket] | None, str]:
    """The shipped brackets of ``env`` by seed, if its task's file was computed from what ``env`` is.

    Returns
    -------
    brackets : dict or None
        ``{seed: ShippedBracket}`` when the file's key equals :func:`bracket_key` of ``env``;
        ``None`` without a file, with an unreadable one, or with another key.
    reason : str
        ``"shipped"``, or why not (``"no shipped file"``, ``"stale: code_sha256 differs"``, ...).
    """
    record = task_of(env.unwrapped)
    if record.minimum_time is None:
        return None, "no bracket"
    try:
        shipped = read_shipped(record.id, root)
    except ValueError as exc:
        return None, f"unreadable: {exc}"
    if shipped is None:
        return None, "no shipped file"
    key = bracket_key(env)
    differs = [name for name in sorted(set(key) | set(shipped.key)) if key.get(name) != shipped.key.get(name)]
    if differs:
        return None, f"stale: {', '.join(differs)} differ{'s' if len(differs) == 1 else ''}"
    return shipped.by_seed(), "shipped"


def matching(
    known: Mapping[int, ShippedBracket] | None, seed: int, initial_state: Sequence[float]
) -> MinimumTime | None:
    """The shipped result for ``seed`` if it is for exactly ``initial_state``, else ``None``."""
    entry = (known or {}).get(int(seed))
    if entry is None or entry.initial_state != tuple(float(v) for v in initial_state):
        return None
    return entry.result


def identical(a: MinimumTime, b: MinimumTime) -> bool:
    """Whether two brackets are the same bit for bit: bounds, ``dt``, method, diagnostics and every input.

    The diagnostics' LP count is left out: a bisection started from another start's hint (the
    chunks of ``tools/ship_brackets.py``) solves a different number of LPs to the same bracket.
    """

    def facts(m: MinimumTime) -> str:
        return json.dumps(
            _plain({k: v for k, v in m.diagnostics.items() if k != "lp_solves"}), sort_keys=True
        )

    return (
        repr((float(a.lower), float(a.upper), float(a.dt), a.method))
        == repr((float(b.lower), float(b.upper), float(b.dt), b.method))
        and facts(a) == facts(b)
        and np.asarray(a.actions).shape == np.asarray(b.actions).shape
        and np.asarray(a.actions).dtype == np.asarray(b.actions).dtype
        and np.ascontiguousarray(a.actions).tobytes() == np.ascontiguousarray(b.actions).tobytes()
    )
