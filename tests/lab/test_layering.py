"""The lab is a room of its own: nothing in fc/ outside fc/lab imports it, but for one
lazily imported front door.

Walks every module of the fc package (outside fc/lab) and every import statement in it,
at module level and inside functions, so a lazy import counts too. The one exception is
``python -m fc``'s command line (fc/__main__.py), which imports the lab inside the dispatch
of the lab's commands only: never at module level, so the emulator's process (``python -m
fc``, ``--help``) never loads it, which is checked in a fresh interpreter.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import fc

FC_DIR = Path(fc.__file__).parent
FRONT_DOOR = {FC_DIR / "__main__.py"}


def _imported_modules(path: Path, module_level_only: bool = False) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    in_functions = {id(n) for f in ast.walk(tree)
                    if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef) for n in ast.walk(f)}
    out = []
    package = ".".join(path.relative_to(FC_DIR.parent).with_suffix("").parts[:-1])
    for node in ast.walk(tree):
        if module_level_only and id(node) in in_functions:
            continue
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


def test_the_front_door_imports_the_lab_only_inside_a_function():
    (front_door,) = FRONT_DOOR
    assert [n for _, n in _imported_modules(front_door, module_level_only=True)
            if _is_lab(n)] == []


def _loads_the_lab(code: str) -> bool:
    """Whether running ``code`` in a fresh interpreter leaves fc.lab in sys.modules."""
    probe = f"{code}\nimport sys\nprint('fc.lab' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout
    return out.split()[-1] == "True"


def test_the_emulator_process_does_not_load_the_lab():
    assert not _loads_the_lab("import fc.__main__")
    help_ = ("import runpy, sys\nsys.argv = ['fc', {}]\ntry:\n"
             "    runpy.run_module('fc', run_name='__main__')\nexcept SystemExit:\n    pass")
    assert not _loads_the_lab(help_.format("'--help'"))
    assert not _loads_the_lab(help_.format("'params-doc'"))
    assert _loads_the_lab(help_.format("'run', '--help'"))  # the probe can see the lab load


def test_the_walk_sees_lab_imports_where_they_are():
    """The checker itself: module-level and lazy (in-function) imports of the lab are found."""
    pkg = FC_DIR / "lab" / "cli.py"
    assert any(_is_lab(n) for _, n in _imported_modules(pkg))
    main = FC_DIR / "__main__.py"
    assert any(_is_lab(n) for _, n in _imported_modules(main))
    assert not any(_is_lab(n) for _, n in _imported_modules(pkg, module_level_only=True))
    flight = FC_DIR / "lab" / "flight.py"  # imports the lab's trajectories at module level
    assert any(_is_lab(n) for _, n in _imported_modules(flight, module_level_only=True))
