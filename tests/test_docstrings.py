"""Module docstrings stay short and true: a one-line summary, a few lines, links that resolve.

Every module under core/, hardware/, app/ and reflectscan/ opens with a docstring whose first
line is one sentence and which is at most :data:`MAX_LINES` lines long (derivations, figures
and history live in docs/).  Every ``docs/NAME.md`` a docstring names, in those folders and in
bench/ and scripts/, exists, and a section title quoted right after it (``docs/method.md,
"Normals"``) is a heading of that file.  Every dotted name of ours in a module docstring
(``core.scene.shading.direct_radiance``) imports.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("core", "hardware", "app", "reflectscan")
MAX_LINES = 12
DOC_REF = re.compile(r'docs/([A-Za-z0-9_./-]+\.md)`{0,2}(?:,\s*(?:section\s+)?"([^"]+)")?')
DOTTED = re.compile(r"(?<![\w./-])((?:core|hardware|app|reflectscan)(?:\.[A-Za-z_]\w*)+)")


def modules(folders=PACKAGES) -> list[Path]:
    return sorted(p for f in folders for p in (ROOT / f).rglob("*.py") if "__pycache__" not in p.parts)


def docstrings(path: Path) -> list[str]:
    """The module's docstring and those of its functions and classes."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = [tree] + [n for n in ast.walk(tree)
                      if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
    return [d for d in (ast.get_docstring(n) for n in nodes) if d]


def module_doc(path: Path) -> str | None:
    return ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))


def headings(doc: Path) -> list[str]:
    return [line.lstrip("#").strip() for line in doc.read_text(encoding="utf-8").splitlines()
            if line.startswith("#")]


def rel(p: Path) -> str:
    return p.relative_to(ROOT).as_posix()


def test_every_module_opens_with_a_short_docstring():
    files = modules()
    assert len(files) > 100 and ROOT / "core/estimation/diffuse.py" in files
    problems = []
    for p in files:
        doc = module_doc(p)
        if not doc:
            problems.append(f"{rel(p)}: no module docstring")
            continue
        lines = doc.splitlines()
        first = lines[0]
        if not (first[:1].isupper() or first[:1] in "`:") or not first.endswith("."):
            problems.append(f"{rel(p)}: first line is not one sentence: {first!r}")
        if len(lines) > 1 and lines[1].strip():
            problems.append(f"{rel(p)}: the summary runs past the first line")
        if len(lines) > MAX_LINES:
            problems.append(f"{rel(p)}: {len(lines)} lines (limit {MAX_LINES}; the rest belongs in docs/)")
    assert problems == [], "\n".join(problems)


def test_docs_named_in_docstrings_exist_with_their_sections():
    seen = 0
    problems = []
    for p in modules(PACKAGES + ("bench", "scripts")):
        for doc in docstrings(p):
            for name, section in DOC_REF.findall(" ".join(doc.split())):
                seen += 1
                target = ROOT / "docs" / name
                if not target.is_file():
                    problems.append(f"{rel(p)}: docs/{name} does not exist")
                elif section and not any(h.startswith(section) for h in headings(target)):
                    problems.append(f'{rel(p)}: docs/{name} has no section "{section}"')
    assert seen > 30
    assert problems == [], "\n".join(problems)


def resolves(name: str) -> bool:
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


@pytest.mark.parametrize("package", PACKAGES)
def test_names_in_module_docstrings_import(package):
    problems = []
    for p in modules((package,)):
        dotted = ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        if p.name != "__main__.py":                # that one runs the program
            importlib.import_module(dotted)       # every module imports on its own
        for name in set(DOTTED.findall(module_doc(p) or "")):
            if not resolves(name.rstrip(".")):
                problems.append(f"{rel(p)}: {name} does not import")
    assert problems == [], "\n".join(problems)
