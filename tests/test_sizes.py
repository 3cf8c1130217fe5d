"""The size rule: no module over 400 lines, no function over 60 lines, outside tests/.

A function's length is counted from its ``def`` line to its last line, docstring
included (``end_lineno - lineno + 1`` of the ast node); methods and nested
functions count on their own.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
#: folders that hold no source of ours (or are tests, which the rule leaves free)
SKIP_DIRS = {"tests", ".venv", "venv", "build", "dist", "node_modules", "__pycache__"}
#: files the rule does not apply to yet, each with its reason.  Remove an entry when its reason is gone.
ALLOWED: set[str] = set()      # no exception


def source_files(root: Path) -> list[Path]:
    """Every ``.py`` file under ``root`` outside tests/, hidden folders and virtual environments."""
    out = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.startswith(".") and not d.endswith(".egg-info")]
        out += [Path(folder) / f for f in files if f.endswith(".py")]
    return sorted(out)


def violations(root: Path, allowed: set[str] = frozenset()) -> list[str]:
    """One line per module over the line limit and per function over the function limit."""
    found = []
    for p in source_files(root):
        rel = p.relative_to(root).as_posix()
        if rel in allowed:
            continue
        text = p.read_text(encoding="utf-8")
        n = len(text.splitlines())
        if n > MAX_MODULE_LINES:
            found.append(f"{rel}: {n} lines (limit {MAX_MODULE_LINES})")
        for node in ast.walk(ast.parse(text, filename=rel)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    found.append(f"{rel}:{node.lineno} {node.name}: {length} lines (limit {MAX_FUNCTION_LINES})")
    return found


def test_no_module_or_function_over_the_limits():
    files = source_files(ROOT)
    names = {p.relative_to(ROOT).as_posix() for p in files}
    assert {"core/estimation/specular.py", "hardware/acquisition.py", "app/rig_controller.py",
            "reflectscan/cli.py", "bench/bench_formfactors.py"} <= names
    assert not any(n.startswith("tests/") for n in names)
    problems = violations(ROOT, ALLOWED)
    assert problems == [], "split these by idea:\n" + "\n".join(problems)


def test_the_check_finds_a_long_function_and_a_long_module(tmp_path):
    (tmp_path / "pkg").mkdir()
    ok = ["def f():"] + [f"    x{i} = {i}" for i in range(59)]                  # 60 lines: allowed
    (tmp_path / "pkg" / "ok.py").write_text("\n".join(ok + [f"z{i} = 0" for i in range(340)]) + "\n")
    long = ["class A:", "    async def g(self):"] + [f"        x{i} = {i}" for i in range(60)]   # g: 61 lines
    (tmp_path / "pkg" / "long.py").write_text("\n".join(long + [f"z{i} = 0" for i in range(340)]) + "\n")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "huge.py").write_text("x = 1\n" * 500)       # tests are exempt
    found = violations(tmp_path)
    assert found == ["pkg/long.py: 402 lines (limit 400)", "pkg/long.py:2 g: 61 lines (limit 60)"]
    assert violations(tmp_path, {"pkg/long.py"}) == []
