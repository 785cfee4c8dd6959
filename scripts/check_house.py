"""Print the functions over the length limit and the modules over the size limit in both packages.

    python scripts/check_house.py [--function-lines 50] [--module-lines 350]

A function's length is its ``def`` line through its last line (decorators and docstring included);
a module's is its line count.  Exits 0 always: it reports, the tests decide.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("lap_model", "lap_blender_addon")


def long_functions(path: Path, limit: int) -> list[tuple[str, int, int]]:
    """(qualified name, first line, length) of every function in ``path`` longer than ``limit`` lines."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    length = child.end_lineno - child.lineno + 1
                    if length > limit:
                        out.append((name, child.lineno, length))
                visit(child, name + ".")

    visit(tree, "")
    return out


def package_files() -> list[Path]:
    """Every Python file of both packages, in name order."""
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def long_modules(limit: int) -> dict[str, int]:
    """{path relative to the root (POSIX): line count} of the package modules longer than ``limit``."""
    out = {}
    for path in package_files():
        lines = len(path.read_text(encoding="utf-8").splitlines())
        if lines > limit:
            out[path.relative_to(ROOT).as_posix()] = lines
    return out


def long_functions_everywhere(limit: int) -> list[str]:
    """``path:line name: N lines`` of every package function longer than ``limit`` lines."""
    return [
        f"{path.relative_to(ROOT).as_posix()}:{line} {name}: {n} lines"
        for path in package_files()
        for name, line, n in long_functions(path, limit)
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--function-lines", type=int, default=50)
    parser.add_argument("--module-lines", type=int, default=350)
    args = parser.parse_args(argv)
    functions = long_functions_everywhere(args.function_lines)
    modules = [f"{rel}: {n} lines" for rel, n in long_modules(args.module_lines).items()]
    print(f"functions over {args.function_lines} lines: {len(functions)}")
    print("\n".join(f"  {f}" for f in functions))
    print(f"modules over {args.module_lines} lines: {len(modules)}")
    print("\n".join(f"  {m}" for m in modules))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
