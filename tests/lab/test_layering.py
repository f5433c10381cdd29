"""The lab is a room of its own: nothing in fc/ outside fc/lab imports it.

Walks every module of the fc package (outside fc/lab) and every import statement in it,
at module level and inside functions, so a lazy import counts too. The one exception is
``python -m fc``'s command line (fc/__main__.py), the front door that dispatches to both
the emulator and the lab's commands.
"""

from __future__ import annotations

import ast
from pathlib import Path

import fc

FC_DIR = Path(fc.__file__).parent
FRONT_DOOR = {FC_DIR / "__main__.py"}


def _imported_modules(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    package = ".".join(path.relative_to(FC_DIR.parent).with_suffix("").parts[:-1])
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the module's package
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base]) if base else ".".join(parts)
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return out


def _is_lab(name: str) -> bool:
    return name == "fc.lab" or name.startswith("fc.lab.")


def test_nothing_in_fc_outside_the_lab_imports_the_lab():
    modules = [p for p in FC_DIR.rglob("*.py")
               if (FC_DIR / "lab") not in p.parents and p not in FRONT_DOOR]
    assert len(modules) > 20  # the walk found the package
    offenders = [f"{p.relative_to(FC_DIR.parent)}:{line} imports {name}"
                 for p in modules for line, name in _imported_modules(p) if _is_lab(name)]
    assert offenders == []


def test_the_walk_sees_lab_imports_where_they_are():
    """The checker itself: module-level and lazy (in-function) imports of the lab are found."""
    pkg = FC_DIR / "lab" / "cli.py"
    assert any(_is_lab(n) for _, n in _imported_modules(pkg))
    main = FC_DIR / "__main__.py"
    assert any(_is_lab(n) for _, n in _imported_modules(main))
