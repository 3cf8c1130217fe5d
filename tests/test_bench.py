"""``bench/run.py --quick``: the table's structure and its provenance (no timing is asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from table import judge  # noqa: E402

pytestmark = pytest.mark.slow


def test_quick_table(tmp_path):
    out = tmp_path / "b.json"
    proc = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--json", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert doc["commit"] == head and doc["quick"] is True
    assert doc["machine"]["cpus"] >= 1 and doc["machine"]["cpu_model"]
    assert doc["versions"]["numpy"] != "missing" and doc["versions"]["embreex"] != "missing"
    names = [r["name"] for r in doc["rows"]]
    for key in ("estimation, duck 128x64", "peak memory", "form factors", "shadow rays", "growth exponent",
                "light move", "time at 64x32", "time at 128x64"):
        assert any(n.strip().startswith(key) for n in names), key
    judged = [r for r in doc["rows"] if r["target"]]
    assert len(judged) == 5 and all(r["status"] == "not judged" for r in judged)
    assert all(r["value"] == r["value"] for r in doc["rows"])          # no NaN
    assert [s["size"] for s in doc["raw"]["sizes"]] == [[64, 32], [128, 64]]
    assert doc["commit"][:12] in proc.stdout and "growth exponent" in proc.stdout


def test_judge():
    assert judge("t", 4.0, "s", "<=", 5.0, True, "slow")["status"] == "met"
    miss = judge("t", 6.0, "s", "<=", 5.0, True, "slow")
    assert miss["status"] == "missed" and miss["note"] == "slow" and miss["target"] == "<= 5 s"
    assert judge("r", 60.0, "%", ">=", 70.0, True, "x")["status"] == "missed"
    assert judge("r", float("nan"), "%", ">=", 70.0, True, "x")["status"] == "missed"
    assert judge("i", 1.0, "s", None, None, True)["status"] == "info"
