"""The ``slow`` and ``gui`` markers are used: the names marked in tests/conftest.py exist, and the quick subset
(``make test-fast``) leaves out every slow and every window test."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from tests.conftest import SLOW_FIXTURES, SLOW_TESTS

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
#: files with window, controller, slow and quick tests, collected by the second test
SAMPLE = ["tests/app/test_rig_controller.py", "tests/app/test_view_framing.py", "tests/cli/test_bad_input.py",
          "tests/cli/test_fuzz.py", "tests/core/test_simulator.py", "tests/core/test_diffuse.py"]


def test_every_name_marked_slow_is_a_test_or_a_fixture_of_its_file():
    missing = [f"{rel}::{name}" for rel, names in SLOW_TESTS.items() for name in names
               if not re.search(rf"^def {name}\(", (TESTS / rel).read_text(), re.M)]
    missing += [f"{rel}::{name} (fixture)" for rel, names in SLOW_FIXTURES.items() for name in names
                if not re.search(rf"^@pytest\.fixture\(scope=\"module\".*\n(def {name}\()", (TESTS / rel).read_text(),
                                 re.M)]
    assert missing == []


def test_the_quick_subset_has_no_slow_and_no_window_test():
    """Collect :data:`SAMPLE` with and without ``-m "not slow and not gui"``: the quick subset keeps the
    controller and CLI tests and drops the marked ones (two collections: ~10 s, itself marked slow)."""
    def collected(*extra: str) -> set[str]:
        r = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                            "-p", "no:xvfb", *extra, *SAMPLE], cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        return {line for line in r.stdout.splitlines() if "::" in line}

    everything = collected()
    quick = collected("-m", "not slow and not gui")
    dropped = everything - quick
    assert quick < everything
    assert not [t for t in quick if t.startswith("tests/app/") and "_controller.py" not in t]     # gui
    assert any("test_rig_controller.py" in t for t in quick) and any("tests/cli/test_bad_input.py" in t for t in quick)
    assert not [t for t in quick if "test_fuzz.py" in t or "test_diffuse.py::test_refined" in t]   # slow
    assert "tests/core/test_diffuse.py::test_edge_corners_are_the_open_boundary_of_patches_that_have_inside_corners" \
        in quick                                                                   # no slow fixture: quick
    assert "tests/core/test_simulator.py::test_glossy_bounce_matches_area_integration" in dropped
    assert "tests/core/test_simulator.py::test_catalogue_is_complete" in quick
