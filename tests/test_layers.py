"""The layer rule: core/ and hardware/ never import the GUI; core/ never imports serial.

Three independent checks: import-linter with the contracts of pyproject.toml,
a scan of every import statement in the source, and a fresh interpreter that
imports all of core/ and hardware/ and looks at what got loaded.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"   # installed beside the interpreter
GUI = {"PySide6", "pyvistaqt", "superqt", "pyqtgraph", "qtpy", "PyQt5", "PyQt6", "shiboken6"}
FORBIDDEN = {"core": GUI | {"serial", "vtk", "pyvista", "app", "hardware", "reflectscan"},
             "hardware": GUI | {"vtk", "pyvista", "app", "reflectscan"}}


def run_lint_imports(cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), "--no-cache", "--no-logo"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_import_linter_contracts_are_kept():
    r = run_lint_imports(ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout
    assert "core is free of Qt, VTK and serial KEPT" in r.stdout
    assert "hardware is free of Qt and VTK KEPT" in r.stdout
    assert "core's stages are layered: session below scene below selection below the rest KEPT" in r.stdout


@pytest.mark.parametrize("package", ["core", "hardware", "app", "reflectscan"])
def test_no_import_cycle(package):
    """No module imports, directly or through others, a module that imports it (lazy imports included)."""
    import grimp

    graph = grimp.build_graph(package, cache_dir=None)
    cycles = sorted({tuple(sorted((m, dep))) for m in graph.modules
                     for dep in graph.find_modules_directly_imported_by(m)
                     if graph.find_shortest_chain(importer=dep, imported=m)})
    assert not cycles, f"import cycles in {package}: {cycles}"


def test_the_cycle_check_sees_a_cycle(tmp_path, monkeypatch):
    import grimp

    (tmp_path / "loop").mkdir()
    (tmp_path / "loop" / "__init__.py").write_text("")
    (tmp_path / "loop" / "a.py").write_text("def f():\n    from loop import b\n")
    (tmp_path / "loop" / "b.py").write_text("from loop import a\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    graph = grimp.build_graph("loop", cache_dir=None)
    assert graph.find_shortest_chain(importer="loop.a", imported="loop.b")
    assert graph.find_shortest_chain(importer="loop.b", imported="loop.a")


def test_import_linter_catches_a_violation(tmp_path):
    """The same contracts, on a copy of the layout where core imports PySide6, do break."""
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    for pkg in ("core", "hardware", "app", "reflectscan"):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    for layer in ("session", "scene", "selection", "estimation", "relight", "export", "sim"):
        (tmp_path / "core" / layer).mkdir()
        (tmp_path / "core" / layer / "__init__.py").write_text("")
    for module in ("progress", "parallel", "indexing", "limits", "errors"):
        (tmp_path / "core" / f"{module}.py").write_text("")
    (tmp_path / "core" / "scene" / "up.py").write_text("from core.estimation import x\n")   # a layer breach
    (tmp_path / "core" / "viewer.py").write_text("from PySide6 import QtWidgets\n")
    (tmp_path / "hardware" / "port.py").write_text("import serial\n")   # allowed in hardware
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    r = run_lint_imports(tmp_path, env)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "core is free of Qt, VTK and serial BROKEN" in r.stdout
    assert "core.viewer -> PySide6" in r.stdout
    assert "hardware is free of Qt and VTK KEPT" in r.stdout
    assert "core's stages are layered: session below scene below selection below the rest BROKEN" in r.stdout
    assert "core.scene.up -> core.estimation" in r.stdout


def imported_modules(path: Path) -> set[str]:
    """Top-level names of every module an import statement in ``path`` names (absolute imports)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr == "import_module" and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            names.add(node.args[0].value.split(".")[0])
    return names


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_no_source_file_of_a_layer_imports_what_it_must_not(layer):
    files = sorted((ROOT / layer).rglob("*.py"))
    assert files, f"{layer}/ has no Python files"
    bad = {str(f.relative_to(ROOT)): sorted(imported_modules(f) & FORBIDDEN[layer]) for f in files}
    bad = {f: m for f, m in bad.items() if m}
    assert not bad, f"forbidden imports in {layer}/: {bad}"


def test_the_scan_sees_every_form_of_import(tmp_path):
    p = tmp_path / "m.py"
    p.write_text(textwrap.dedent("""
        import os, serial.tools.list_ports
        from PySide6.QtCore import QObject
        from . import sibling
        def later():
            import pyvistaqt
            importlib.import_module("superqt.utils")
    """))
    assert imported_modules(p) == {"os", "serial", "PySide6", "pyvistaqt", "superqt"}


def test_importing_core_and_hardware_loads_no_gui_module():
    """Import every module of core/ and hardware/ in a fresh interpreter; no GUI module may load.

    A module that fails to import (work in progress of another test's owner)
    is left out here; its own tests fail for that, and the static checks above
    still cover its source.
    """
    code = textwrap.dedent("""
        import importlib, pkgutil, sys, core, hardware
        ok = []
        for pkg in (core, hardware):
            for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
                try:
                    importlib.import_module(m.name)
                    ok.append(m.name)
                except ImportError:
                    pass
        loaded = {name.split(".")[0] for name in sys.modules}
        print(" ".join(ok))
        print(" ".join(sorted(loaded & {"PySide6", "pyvistaqt", "superqt", "qtpy", "vtkmodules", "pyvista"})))
    """)
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    imported, gui = (r.stdout.split("\n") + [""])[:2]
    expected = {"core.session.folder", "core.session.rig", "core.session.images", "core.scene.raycast"}
    assert expected <= set(imported.split())
    assert gui.strip() == "", f"importing core/ and hardware/ loaded {gui}"
