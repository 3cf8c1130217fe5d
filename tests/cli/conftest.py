"""Fixtures of the command-line tests: one way to run ``reflectscan`` in-process and one as a subprocess.

Both give a :class:`Ran` (exit code, stdout, stderr), so a test reads the same
three things whichever way the command ran.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

import pytest

from reflectscan.cli import main

ROOT = Path(__file__).resolve().parents[2]
#: the command line, run by the interpreter running the tests (never a path into a .venv)
REFLECTSCAN = [sys.executable, "-m", "reflectscan"]


#: runs ``reflectscan ARGV`` in a child that SIGKILLs itself (``os._exit`` is no cleaner: no finally runs) right
#: after ``core.session.MODULE``'s rename onto a name starting with ``sys.argv[2]``
_KILLED = """
import os, signal, sys
from pathlib import Path
from importlib import import_module
from reflectscan.cli import main
module = import_module("core.session." + sys.argv[1])
real = os.replace
def replace(a, b):
    real(a, b)
    if Path(b).name.startswith(sys.argv[2]):
        os.kill(os.getpid(), signal.SIGKILL)
module.os.replace = replace
main(sys.argv[3:])
"""


def killed_after_rename(module: str, name: str, argv: Sequence[str]) -> None:
    """Run ``reflectscan argv`` until ``core.session.<module>`` renames onto a name starting with ``name``,
    then SIGKILL it there (asserts it died so)."""
    ran = subprocess.run([sys.executable, "-c", _KILLED, module, name, *argv], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert ran.returncode == -9, ran.stderr


class Ran(NamedTuple):
    """What a run of the command line gave: exit ``code``, ``out`` (stdout) and ``err`` (stderr)."""

    code: int
    out: str
    err: str


@pytest.fixture
def cli(capfd: pytest.CaptureFixture[str]) -> Callable[[Sequence[str]], Ran]:
    """``cli(argv)`` runs :func:`reflectscan.cli.main` in-process; an argparse exit gives its code.

    Output printed before the call is dropped, so ``out`` and ``err`` are the run's own.
    """

    def run(argv: Sequence[str]) -> Ran:
        capfd.readouterr()
        try:
            code = main(list(argv))
        except SystemExit as e:      # argparse refusals, --help, --version
            code = int(e.code or 0)
        out, err = capfd.readouterr()
        return Ran(code, out, err)

    return run


@pytest.fixture
def cli_process() -> Callable[..., Ran]:
    """``cli_process(*args, cwd=ROOT, timeout=120, env=None)`` runs ``python -m reflectscan`` in a subprocess."""

    def run(*args: str, cwd: Path = ROOT, timeout: float = 120, env: dict[str, str] | None = None) -> Ran:
        r = subprocess.run([*REFLECTSCAN, *args], cwd=cwd, env=env, capture_output=True, text=True,
                           timeout=timeout)
        return Ran(r.returncode, r.stdout, r.stderr)

    return run


@pytest.fixture
def reflectscan_command() -> list[str]:
    """The argv prefix starting the command line (for tests that need a ``Popen`` to signal)."""
    return list(REFLECTSCAN)


def simulated_and_estimated(tmp_path_factory: pytest.TempPathFactory, obj: str) -> Path:
    """A small simulated ``obj`` (32 x 16, five lights) with its results, for a module's tests to copy."""
    out = tmp_path_factory.mktemp("estimated") / obj
    assert main(["simulate", obj, "--out", str(out), "--size", "32x16", "--lights", "0,5,20,33,40"]) == 0
    assert main(["estimate", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def estimated_once(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small simulated sphere with its results, built once per module (tests copy it)."""
    return simulated_and_estimated(tmp_path_factory, "sphere")


@pytest.fixture
def session_copy(estimated_once: Path, tmp_path: Path) -> Path:
    """A copy of :func:`estimated_once` of the test's own (links kept as links)."""
    return Path(shutil.copytree(estimated_once, tmp_path / "sphere", symlinks=True))
