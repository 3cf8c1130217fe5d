"""pytest imports test modules by their base name (rootdir-relative, no __init__): two files of one name break
collection of the whole suite, so every test module's name is unique."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def test_every_test_module_has_a_unique_name():
    names = Counter(p.name for p in TESTS.rglob("test_*.py") if "data" not in p.parts)
    assert [n for n, c in names.items() if c > 1] == []
