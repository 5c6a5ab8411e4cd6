"""Which project packages a folder of modules imports (read from the source, nothing is run)."""

from __future__ import annotations

import ast
from pathlib import Path


def imported_modules(folder: Path, packages: tuple[str, ...]) -> set[str]:
    """Every module of `packages` (top-level names) that a .py file below `folder` imports."""
    names: set[str] = set()
    for path in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                candidates = [node.module]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            names.update(name for name in candidates if name.split(".")[0] in packages)
    return names
