"""The package's shape: no import cycles (lazy imports included), dependencies one way, no
private names across modules, and every documented name importable."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The folders and the import package each installs as (pyproject.toml's package-dir).
FOLDERS = {"viapoint": "viapoint", "env": "viapoint.env", "optimizers": "viapoint.optimizers",
           "service": "viapoint.service", "experiments": "viapoint.experiments"}
#: Which top-level rooms each may import (DESIGN: env knows nothing of the others, ...).
ALLOWED = {
    "viapoint.env": {"viapoint.env"},
    "viapoint.optimizers": {"viapoint.env", "viapoint.optimizers"},
    "viapoint.experiments": {"viapoint", "viapoint.env", "viapoint.optimizers", "viapoint.experiments"},
    "viapoint.service": {"viapoint", "viapoint.env", "viapoint.optimizers", "viapoint.experiments", "viapoint.service"},
}
#: Inside env, each sub-package may import only those before it.
ENV_ORDER = ["robot", "core", "problem", "motion", "envs"]


def _modules() -> dict[str, Path]:
    out = {}
    for folder, package in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join((package, *parts))] = path
    return out


MODULES = _modules()


def _bound(path: Path) -> set[str]:
    """Names a package's ``__init__`` binds by importing them (they hide a submodule of that name)."""
    tree = ast.parse(path.read_text())
    return {alias.asname or alias.name for node in tree.body if isinstance(node, ast.ImportFrom)
            for alias in node.names}


BOUND = {name: _bound(path) for name, path in MODULES.items() if path.name == "__init__.py"}


def _imports(name: str, path: Path) -> list[tuple[str, str, int]]:
    """(imported module, imported name or '', line) for every import in the file, at any depth
    (functions' lazy imports too, and those under ``if TYPE_CHECKING``)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, "", node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            for alias in node.names:
                child = f"{base}.{alias.name}"
                is_module = child in MODULES and alias.name not in BOUND.get(base, set())
                found.append((child, "", node.lineno) if is_module else (base, alias.name, node.lineno))
    return [item for item in found if item[0] == "viapoint" or item[0].startswith("viapoint.")]


IMPORTS = {name: _imports(name, path) for name, path in MODULES.items()}
GRAPH = {name: sorted({module for module, _, _ in found if module in MODULES}) for name, found in IMPORTS.items()}


def _cycles(graph: dict[str, list[str]]) -> list[list[str]]:
    """Every cycle a depth-first walk of ``graph`` closes."""
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for other in graph[node]:
            if state.get(other) == 1:
                cycles.append([*stack[stack.index(other):], other])
            elif other not in state:
                visit(other)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)
    return cycles


def test_no_import_cycles():
    cycles = _cycles(GRAPH)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_check_sees_cycles_and_lazy_imports():
    assert _cycles({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c", "a"]]
    assert _cycles({"a": ["b"], "b": [], "c": ["a", "b"]}) == []
    # the CLI imports the service inside its command functions only
    assert any(module.startswith("viapoint.service") for module in GRAPH["viapoint.cli"])


def _room(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else module


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _room(m) in ALLOWED))
def test_dependencies_point_one_way(module):
    room = _room(module)
    for imported in GRAPH[module]:
        assert _room(imported) in ALLOWED[room], f"{module} imports {imported}"
        if room == "viapoint.env" and module.count(".") >= 3 and imported.count(".") >= 3:
            mine, theirs = module.split(".")[2], imported.split(".")[2]
            assert ENV_ORDER.index(theirs) <= ENV_ORDER.index(mine), f"{module} imports {imported}"


def test_the_service_uses_the_optimisers_public_surface():
    """The job schema and runner come from ``viapoint.optimizers`` itself, not its modules."""
    reaching = [f"{name} imports {module}" for name in MODULES if name.startswith("viapoint.service")
                for module in GRAPH[name] if module.startswith("viapoint.optimizers.")]
    assert not reaching, "\n".join(reaching)


def test_no_private_name_crosses_a_module():
    crossing = [f"{name}:{line} imports {module}.{item}"
                for name, found in IMPORTS.items() for module, item, line in found
                if (item.startswith("_") and item != "__version__") or module.rsplit(".", 1)[-1].startswith("_")]
    assert not crossing, "\n".join(crossing)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_says_what_it_exports(module):
    """Each module's ``__all__`` names what it defines, and lists what other modules import of it."""
    loaded = importlib.import_module(module)
    exported = getattr(loaded, "__all__", None)
    if module.endswith(("cli", "__main__")) or (exported is None and not module.count(".")):
        return
    assert exported is not None, f"{module} has no __all__"
    for name in exported:
        assert hasattr(loaded, name), f"{module}.__all__ names {name!r}, which it lacks"
    used = {item for other, found in IMPORTS.items() if other != module
            for imported, item, _ in found if imported == module and item}
    missing = sorted(used - set(exported) - {"__version__"})
    assert not missing, f"{module} is imported for {missing}, which its __all__ leaves out"


#: The names the README and docs tell users to import, with the names each package exports.
DOCUMENTED = {
    "viapoint": ["__version__"],
    "viapoint.env": None,
    "viapoint.optimizers": None,
    "viapoint.env.core": None,
    "viapoint.env.robot": None,
    "viapoint.env.problem": None,
    "viapoint.env.envs": None,
    "viapoint.env.motion.retime": ["retime", "retime_plan"],
    "viapoint.env.motion.simulate": ["simulate", "replay"],
}


@pytest.mark.parametrize("module", sorted(DOCUMENTED))
def test_every_documented_name_imports(module):
    loaded = importlib.import_module(module)
    names = DOCUMENTED[module] or loaded.__all__
    assert names
    for name in names:
        assert getattr(loaded, name) is not None, f"{module}.{name}"


def test_the_readme_imports_work():
    """Every ``from viapoint... import ...`` line of the README and docs runs."""
    lines = {line.strip() for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
             for line in doc.read_text().splitlines() if line.strip().startswith("from viapoint")}
    assert lines
    for line in sorted(lines):
        exec(compile(line, "<readme>", "exec"), {})


#: Parameters that carry one of the package's own objects: they must say which.
BACK_REFERENCES = {"problem", "scene", "evaluator", "layout", "robot", "batch", "store", "runner", "request"}


def test_no_untyped_back_references():
    untyped = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not node.name.startswith("<"):
                arguments = [*node.args.posonlyargs, *node.args.args, *node.args.kwonlyargs]
                untyped += [f"{name}.{node.name}({a.arg})" for a in arguments
                            if a.arg in BACK_REFERENCES and a.annotation is None]
    assert not untyped, "\n".join(untyped)
