"""Where a figure comes from: the git commit, the date, the machine and the versions.

Shared by ``reflectscan report`` and ``bench/run.py``, so that every figure
they write carries the commit it was measured at.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

#: distributions whose versions are recorded
PACKAGES = ("reflectscan", "numpy", "scipy", "embreex", "OpenImageIO", "trimesh", "matplotlib")
#: the repository holding this package (for the commit)
REPO = Path(__file__).resolve().parents[2]


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def commit() -> tuple[str, bool]:
    """(commit hash or ``"unknown"``, whether tracked files differ from it)."""
    head = _git("rev-parse", "HEAD")
    if head is None:
        return "unknown", False
    return head, bool(_git("status", "--porcelain", "--untracked-files=no"))


def versions() -> dict[str, str]:
    """Python's and each of :data:`PACKAGES`' version (``"missing"`` when not installed)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def cpu_model() -> str:
    """The CPU's model name (Linux ``/proc/cpuinfo``), else ``platform.processor()``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict:
    """CPU count and model, memory (GB), platform and the 1-minute load average now."""
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        mem = float("nan")
    return {"cpus": os.cpu_count(), "cpu_model": cpu_model(), "memory_gb": round(mem, 1),
            "platform": platform.platform(), "load_start": os.getloadavg()[0]}


def provenance() -> dict:
    """Commit, dirty flag, UTC date, versions and the command line."""
    head, dirty = commit()
    return {"commit": head, "dirty": dirty,
            "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "versions": versions(), "argv": sys.argv}
