"""The source scan tests/test_layering.py and tests/test_imports.py share: the package's modules by dotted name,
and the absolute names an import statement asks for (not a test module: no test in it)."""

from __future__ import annotations

import ast
from pathlib import Path


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every module under ``root`` (a package's ``__init__`` is the package)."""
    return {".".join(f.relative_to(root.parent).with_suffix("").parts).removesuffix(".__init__"): f
            for f in root.rglob("*.py")}


def targets(node: ast.Import | ast.ImportFrom, mod: str, path: Path) -> list[str]:
    """The absolute names an import statement in module ``mod`` (file ``path``) asks for (``from a import b``
    asks for ``a.b``; relative imports resolved)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = node.module or ""
    if node.level:
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for _ in range(node.level - 1):
            pkg = pkg.rpartition(".")[0]
        base = f"{pkg}.{base}" if base else pkg
    return [f"{base}.{a.name}" for a in node.names]
