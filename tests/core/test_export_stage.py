"""An export killed mid-write (SIGKILL: no clean-up ran) leaves its staging folder; the next export removes it."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from core.export.job import clean_stale_stages, write_staged

_KILLED_EXPORT = """
import sys, time
from pathlib import Path
from core.export.job import write_staged
def write(path):
    path.write_bytes(b"x" * 1000)
    Path(sys.argv[2]).touch()                # tell the test the stage is there
    time.sleep(60)
write_staged(write, Path(sys.argv[1]) / "duck.obj")
"""


def _dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def _writer(path: Path) -> list[Path]:
    path.write_text("model")
    return [path]


def test_a_sigkilled_export_leaves_its_stage_and_the_next_export_removes_it(tmp_path):
    ready = tmp_path / "ready"
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_EXPORT, str(out), str(ready)],
                            cwd=Path(__file__).resolve().parents[2])
    try:
        deadline = time.monotonic() + 60
        while not ready.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ready.exists(), "the export never started"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    left = [p for p in out.iterdir() if p.name.startswith(".tmp-export-")]
    assert len(left) == 1 and (left[0] / "duck.obj").stat().st_size == 1000
    assert write_staged(_writer, out / "duck.obj") == [out / "duck.obj"]
    assert sorted(p.name for p in out.iterdir()) == ["duck.obj"]
    assert (out / "duck.obj").read_text() == "model"


def test_only_stages_of_this_hosts_ended_exports_are_removed(tmp_path):
    host = socket.gethostname()
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        names = {"dead": f".tmp-export-{_dead_pid()}@{host}-abcd_123",
                 "running": f".tmp-export-{sleeper.pid}@{host}-abcd_123",
                 "ours": f".tmp-export-{os.getpid()}@{host}-abcd_123",
                 "other host": f".tmp-export-{_dead_pid()}@{host}x-abcd_123",
                 "older form": ".tmp-export-abcd_123",
                 "user's": "tmp-export-1@host-abcd_123"}
        for n in names.values():
            (tmp_path / n).mkdir()
            (tmp_path / n / "f").write_text("kept?")
        (tmp_path / f".tmp-export-{_dead_pid()}@{host}-file_123").write_text("a file, not a stage")
        removed = clean_stale_stages(tmp_path)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert removed == [tmp_path / names["dead"]]
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == sorted(
        n for k, n in names.items() if k != "dead")
    assert len(list(tmp_path.iterdir())) == len(names)
