"""Print the import loops of both packages, the imports of another module's ``_private`` name, and what
the shipped runtime reaches that it must not (the synthetic-data generator, training, evaluation).

    python scripts/check_imports.py

The graph is read from the source (``ast``), so it sees the imports inside functions too, which a
look at ``sys.modules`` after ``import`` would miss.  Exits 0 always: it reports, the tests decide.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("lap_model", "lap_blender_addon")
# Every first-party tree whose files may not reach into another module's private names.
SOURCE_TREES = (*PACKAGES, "tests", "scripts", "benchmarks")
# The shipped path: what a reconstruction (the API, the command line, the add-on) runs.
RUNTIME_ROOTS = (
    "lap_model.camera", "lap_model.renderer", "lap_model.networks", "lap_model.model", "lap_model.prior",
    "lap_model.inference", "lap_model.phototexture", "lap_model.mesh", "lap_model.head", "lap_model.export",
    "lap_model.weights", "lap_model.config", "lap_model.results", "lap_model.reconstruct", "lap_model.cli",
    "lap_blender_addon",
)  # fmt: skip
# What the runtime never imports: the data generator, training, evaluation and comparison, research.
NOT_RUNTIME = ("lap_model.data", "lap_model.training", "lap_model.train", "lap_model.evaluate",
               "lap_model.compare", "research")  # fmt: skip


def module_name(path: Path) -> str:
    """``lap_model/inference/__init__.py`` -> ``lap_model.inference``."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def package_modules() -> dict[str, Path]:
    """{dotted name: file} of every module of both packages."""
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _base(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module a ``from ... import`` reads from."""
    if node.level == 0:
        return node.module or ""
    parts = module.split(".") if is_package else module.split(".")[:-1]
    parts = parts[: len(parts) - (node.level - 1)]
    return ".".join(parts + ([node.module] if node.module else []))


def imported_names(path: Path) -> list[tuple[str, str | None, int]]:
    """(absolute module, imported name or None for ``import X``, line) of every import in ``path``,
    at any depth (inside functions too)."""
    module = module_name(path) if path.is_relative_to(ROOT) else path.stem
    is_package = path.name == "__init__.py"
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, None, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _base(module, is_package, node)
            out += [(base, alias.name, node.lineno) for alias in node.names]
    return out


def _known(name: str, modules: dict[str, Path]) -> str | None:
    """The nearest enclosing package module of a dotted name (None: not first-party)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


@cache
def import_graph() -> dict[str, frozenset[str]]:
    """{module: the package modules it imports} over both packages, imports inside functions included.
    ``from pkg import sub`` counts as importing ``pkg.sub`` when that is a module."""
    modules = package_modules()
    graph = {}
    for name, path in modules.items():
        targets = set()
        for base, imported, _ in imported_names(path):
            full = f"{base}.{imported}" if imported else base
            target = _known(full if full in modules else base, modules)
            if target and target != name:
                targets.add(target)
        graph[name] = frozenset(targets)
    return graph


def import_loops() -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    graph, index, low, stack, on_stack, loops = import_graph(), {}, {}, [], set(), []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in graph[node]:
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                loops.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(loops)


def reachable(roots=RUNTIME_ROOTS) -> dict[str, str]:
    """{module: the module that first imports it} of everything the roots (and their submodules) reach."""
    graph = import_graph()
    start = [m for m in graph if any(m == r or m.startswith(r + ".") for r in roots)]
    parent = {m: m for m in start}
    todo = list(start)
    while todo:
        for succ in sorted(graph[todo.pop()] - parent.keys()):
            parent[succ] = next(m for m in graph if succ in graph[m] and m in parent)
            todo.append(succ)
    return parent


def runtime_leaks() -> list[str]:
    """``module <- importer <- ...`` for every forbidden module the shipped runtime reaches."""
    parent = reachable()
    out = []
    for module in sorted(m for m in parent if m.startswith(NOT_RUNTIME)):
        chain = [module]
        while parent[chain[-1]] != chain[-1]:
            chain.append(parent[chain[-1]])
        out.append(" <- ".join(chain))
    return out


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _first_party(module: str) -> bool:
    return module.split(".")[0] in SOURCE_TREES or module.split(".")[0] == "research"


def _module_aliases(tree: ast.AST, base_of) -> dict[str, str]:
    """{local name: first-party module} bound by ``import X [as Y]`` and ``from P import module``."""
    modules, aliases = package_modules(), {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _first_party(alias.name):
                    local = alias.asname or alias.name.split(".")[0]
                    aliases[local] = alias.name if alias.asname else alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            base = base_of(node)
            for alias in node.names:
                if f"{base}.{alias.name}" in modules:
                    aliases[alias.asname or alias.name] = f"{base}.{alias.name}"
    return aliases


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` of a Name / Attribute chain (None for anything else)."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return ".".join([node.id, *reversed(parts)])


def private_uses(path: Path) -> list[str]:
    """``path:line module._name`` of every use in ``path`` of another first-party module's private
    name: ``from X import _name`` and ``X._name`` on an imported module."""
    rel = path.relative_to(ROOT).as_posix()
    module, is_package = module_name(path), path.name == "__init__.py"
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = [
        f"{rel}:{line} {base}.{name}"
        for base, name, line in imported_names(path)
        if name and _is_private(name) and _first_party(base)
    ]
    aliases = _module_aliases(tree, lambda node: _base(module, is_package, node))
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _is_private(node.attr):
            owner = _dotted(node.value)
            if owner and owner.split(".")[0] in aliases:
                target = aliases[owner.split(".")[0]] + owner[len(owner.split(".")[0]):]
                out.append(f"{rel}:{node.lineno} {target}.{node.attr}")
    return out


def source_files() -> list[Path]:
    """Every Python file of the packages, tests, scripts and benchmarks."""
    return sorted(p for tree in SOURCE_TREES for p in (ROOT / tree).rglob("*.py"))


def private_uses_everywhere() -> list[str]:
    return [use for path in source_files() for use in private_uses(path)]


def main() -> int:
    loops = import_loops()
    print(f"import loops: {len(loops)}")
    print("\n".join("  " + " <-> ".join(loop) for loop in loops))
    leaks = runtime_leaks()
    print(f"modules the runtime must not reach but does: {len(leaks)}")
    print("\n".join(f"  {leak}" for leak in leaks))
    uses = private_uses_everywhere()
    print(f"uses of another module's private name: {len(uses)}")
    print("\n".join(f"  {use}" for use in uses))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
