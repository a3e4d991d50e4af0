"""The package's structure: layers without upward imports, no import circles, tasks named in few places.

The layer order is written once, here (CONTRIBUTING.md shows the same picture). A module may
import only from its own layer or the layers below it; the import graph between the package's
modules has no circle; an import inside a function is allowed only for a module that needs an
optional dependency (torch, stable-baselines3, Ray, Optuna, matplotlib, Minari, ...) when it is
imported; no module imports another module's private name.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

import fts_gym
from fts_gym.envs.registry import tasks

PACKAGE = Path(fts_gym.__file__).parent

#: Bottom to top: (layer, module prefixes). A module belongs to the layer of its longest prefix.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("core", ("fts_gym._version", "fts_gym.core")),
    ("systems", ("fts_gym.systems",)),
    ("envs", ("fts_gym.envs", "fts_gym.wrappers", "fts_gym.sb3")),
    ("controllers", ("fts_gym.controllers", "fts_gym.policies")),
    ("optimal", ("fts_gym.optimal", "fts_gym.analysis")),
    ("tasks", ("fts_gym.tasks", "fts_gym")),
    ("evaluation", ("fts_gym.evaluation",)),
    ("benchmark", ("fts_gym.benchmark",)),
    ("datasets", ("fts_gym.datasets",)),
    ("training", ("fts_gym.training",)),
    ("experiments", ("fts_gym.experiments",)),
    ("cli", ("fts_gym.cli", "fts_gym.__main__")),
)

#: Third-party packages that are optional extras: the only reason to import inside a function.
OPTIONAL = frozenset(
    {
        "torch",
        "stable_baselines3",
        "sb3_contrib",
        "ray",
        "optuna",
        "matplotlib",
        "minari",
        "h5py",
        "yaml",
        "pygame",
        "moviepy",
        "onnxruntime",
        "highspy",
        "tqdm",
        "rich",
    }
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES: dict[str, Path] = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
TREES: dict[str, ast.Module] = {
    name: ast.parse(path.read_text(encoding="utf-8")) for name, path in MODULES.items()
}


def _resolve(name: str) -> str | None:
    """The package module ``name`` refers to (``fts_gym.a.b.func`` -> ``fts_gym.a.b``)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _layer(module: str) -> int:
    best, index = "", -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > len(best):
                best, index = prefix, i
    return index


def _imports(module: str) -> list[tuple[str, ast.ImportFrom | ast.Import, bool]]:
    """``(target module, node, inside a function)`` for every import of a package module."""
    tree = TREES[module]
    inner = {
        id(node)
        for fn in ast.walk(tree)
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))
        for node in ast.walk(fn)
        if isinstance(node, (ast.Import, ast.ImportFrom))
    }
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if name.split(".")[0] != "fts_gym":
                continue
            target = _resolve(name)
            if target is not None and target != module:
                out.append((target, node, id(node) in inner))
    return out


def _imports_optional_directly(module: str) -> bool:
    for node in TREES[module].body:
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] in OPTIONAL for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in OPTIONAL:
            return True
    return False


def _needs_optional(module: str, seen: frozenset[str] = frozenset()) -> bool:
    """Whether importing ``module`` imports an optional dependency (at its top level, or through a module it imports there)."""
    if _imports_optional_directly(module):
        return True
    top_level = {
        target
        for target, node, inside in _imports(module)
        if not inside and any(node is statement for statement in TREES[module].body)
    }
    return any(_needs_optional(t, seen | {module}) for t in top_level - seen - {module})


def test_every_module_has_a_layer() -> None:
    assert [m for m in MODULES if _layer(m) < 0] == []


def test_no_upward_imports() -> None:
    upward = [
        f"{module} ({LAYERS[_layer(module)][0]}) imports {target} ({LAYERS[_layer(target)][0]})"
        for module in MODULES
        for target, _, _ in _imports(module)
        if _layer(target) > _layer(module)
    ]
    assert upward == []


def test_no_import_circles() -> None:
    graph = {m: sorted({t for t, _, _ in _imports(m)}) for m in MODULES}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for module in graph:
        if module not in index:
            visit(module)
    assert circles == []


def test_imports_inside_functions_only_for_optional_dependencies() -> None:
    deferred = [
        f"{module}:{node.lineno} imports {target} inside a function"
        for module in MODULES
        for target, node, inside in _imports(module)
        if inside and not _needs_optional(target)
    ]
    assert deferred == []


def test_no_private_name_is_imported_from_another_module() -> None:
    private = [
        f"{module}:{node.lineno} imports {node.module}.{alias.name}"
        for module in MODULES
        for target, node, _ in _imports(module)
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
        if alias.name.startswith("_") and not alias.name.startswith("__")
    ]
    assert sorted(set(private)) == []


def _code_strings_and_names(tree: ast.Module) -> set[str]:
    """String constants (docstrings left out) and identifiers of a module: what its code names."""
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            out.add(node.value)
        elif isinstance(node, ast.Name):
            out.add(node.id)
        elif isinstance(node, ast.Attribute):
            out.add(node.attr)
        elif isinstance(node, ast.alias):
            out.add(node.name.rpartition(".")[2])
            if node.asname:
                out.add(node.asname)
        elif isinstance(node, ast.ClassDef):
            out.add(node.name)
    return out


@pytest.mark.parametrize("record", tasks(), ids=lambda r: r.id)
def test_a_task_is_named_in_at_most_three_modules(record) -> None:
    """Its env module, its task record and at most one more: no table or ``if`` keyed by it elsewhere."""
    names = {record.id, record.env_class.__name__}
    if record.vector_env_class is not None:
        names.add(record.vector_env_class.__name__)
    # Whole names only: MultiObstacleReachingEnv does not name ObstacleReachingEnv.
    pattern = re.compile("|".join(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])" for name in names))
    seen = {
        module
        for module, tree in TREES.items()
        if any(pattern.search(text) for text in _code_strings_and_names(tree))
    }
    assert len(seen) <= 3, sorted(seen)


def test_the_command_line_and_the_package_import_no_optional_dependency() -> None:
    """``fts-gym compare --pretrained`` runs on the lean install: no torch, SB3, Ray, Optuna or matplotlib at import."""
    import subprocess

    code = (
        "import sys, fts_gym, fts_gym.cli, fts_gym.evaluation, fts_gym.benchmark.reporting;"
        f"print(sorted(m for m in {sorted(OPTIONAL)!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
