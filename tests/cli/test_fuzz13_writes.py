"""fuzz13: writes stopped by SIGKILL among their renames, and writers of the window without the lock.

``residuals`` publishes its maps and ``residuals.json`` by the three renames ``select`` uses
(``core.session.swap``), but a SIGKILL among them was completed by nobody: after the second rename the new maps
stayed beside the old ``residuals.json`` for good, after the first the old maps stayed hidden as
``.old-residuals-PID`` and ``residuals/`` was gone.  The next writer now completes (or undoes) them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from core.session.lock import SessionLock
from tests.cli.conftest import killed_after_rename


def kill_residuals_at(session: Path, name: str) -> None:
    """``residuals session`` killed right after its rename onto ``name`` (``.old-residuals-PID``, ``residuals``)."""
    killed_after_rename("swap", name, ["residuals", str(session)])


def summary_lights(results: Path) -> list[int]:
    return [x["light"] for x in json.loads((results / "residuals.json").read_text())["lights"]]


@pytest.fixture
def with_residuals(session_copy: Path, cli) -> Path:
    """The sphere with residuals of lights 0 and 5 only (a residuals.json the next run's differs from)."""
    assert cli(["residuals", str(session_copy)]).code == 0
    results = session_copy / "results"
    summary = json.loads((results / "residuals.json").read_text())
    summary["lights"] = [x for x in summary["lights"] if x["light"] in (0, 5)]
    (results / "residuals.json").write_text(json.dumps(summary))
    for p in (results / "residuals").iterdir():
        if p.name not in ("light_00.exr", "light_05.exr"):
            p.unlink()
    return session_copy


def test_residuals_killed_after_the_new_maps_went_in_are_completed_by_the_next_writer(with_residuals, cli):
    """The kill after the second rename: new maps in ``residuals/``, the old summary beside them, the pending
    summary in the folder.  The next writer (a ``select``) puts the summary in place and the old maps go."""
    results = with_residuals / "results"
    kill_residuals_at(with_residuals, "residuals")
    assert summary_lights(results) == [0, 5]       # the state the kill left: five new maps, the old summary
    assert (results / "residuals" / ".pending-residuals.json").is_file()
    assert cli(["select", str(with_residuals), "--th1", "30"]).code == 0
    maps = sorted(int(p.stem[len("light_"):]) for p in (results / "residuals").glob("light_*.exr"))
    assert summary_lights(results) == maps == [0, 5, 20, 33, 40]
    assert not [p for p in results.rglob(".*")]


def test_residuals_killed_with_the_old_maps_aside_get_them_back(with_residuals, cli):
    """The kill after the first rename: ``residuals/`` hidden as ``.old-residuals-PID``, the new maps in a stage.
    The next writer puts the old folder back (it matches the old summary) and drops the stage."""
    results = with_residuals / "results"
    kill_residuals_at(with_residuals, ".old-residuals-")
    assert not (results / "residuals").exists()
    assert [p.name for p in results.iterdir() if p.name.startswith(".tmp-residuals-")]
    assert cli(["select", str(with_residuals), "--th1", "30"]).code == 0
    assert sorted(p.name for p in (results / "residuals").iterdir()) == ["light_00.exr", "light_05.exr"]
    assert summary_lights(results) == [0, 5]
    assert not [p for p in results.rglob(".*")]


def test_the_windows_residuals_wait_for_the_lock(session_copy):
    """The window's residuals job wrote without the writer lock, beside a running ``estimate`` of the folder."""
    from app.estimation_controller import residuals_job as window_job
    from core.errors import InvalidInput
    from core.relight.residuals import residuals_job
    assert window_job is residuals_job
    from core.session import Session
    before = sorted(p.relative_to(session_copy) for p in session_copy.rglob("*"))
    with SessionLock(session_copy, "reflectscan estimate"), pytest.raises(InvalidInput, match="in use by another"):
        next(residuals_job(Session.open(session_copy), "results"))
    assert sorted(p.relative_to(session_copy) for p in session_copy.rglob("*")) == before


@pytest.mark.parametrize("command, named", [("residuals", "results/residuals/light_00.exr"),
                                            ("select", "selection/")])
def test_a_full_disk_under_a_staged_publication_names_the_file_asked_for(with_residuals, command, named):
    """A full disk while ``residuals`` or ``select`` wrote into its hidden stage named the stage's file
    (``results/.tmp-residuals-lmui0p70/light_40.exr``), a name the user never sees; the rest is kept."""
    from tests.cli.conftest import REFLECTSCAN
    from tests.cli.test_bad_input import one_line_error
    from tests.cli.test_fuzz7_disk import run_limited
    before = sorted(p.relative_to(with_residuals) for p in with_residuals.rglob("*") if p.name != ".reflectscan.lock")
    ran = run_limited(1000, *REFLECTSCAN, command, str(with_residuals))
    line = one_line_error(ran.code, ran.err, str(with_residuals / named), command=command)
    assert ".tmp-" not in line
    assert sorted(p.relative_to(with_residuals) for p in with_residuals.rglob("*")) == before


@pytest.mark.parametrize("command", ["estimate", "residuals", "select"])
def test_a_file_system_that_takes_no_lock_is_named_with_what_to_do(session_copy, cli, monkeypatch, command):
    """NFS without its lock daemon answers flock with ENOLCK: the writer ended with "error: No locks
    available", naming no file."""
    import errno
    import fcntl

    from core.session import lock
    from tests.cli.test_bad_input import one_line_error
    real = fcntl.flock

    def flock(fd, op):
        if op & fcntl.LOCK_EX:
            raise OSError(errno.ENOLCK, os.strerror(errno.ENOLCK))
        return real(fd, op)

    monkeypatch.setattr(lock.fcntl, "flock", flock)
    before = sorted(p.relative_to(session_copy) for p in session_copy.rglob("*"))
    code, _, err = cli([command, str(session_copy)])
    one_line_error(code, err, str(session_copy / ".reflectscan.lock"), "No locks available",
                   "copy the session to a local disk", command=command)
    assert sorted(p.relative_to(session_copy) for p in session_copy.rglob("*")) == before


def test_a_lock_file_another_user_left_is_taken_over_when_no_one_holds_it(session_copy, cli, monkeypatch):
    """A writer of another user killed (SIGKILL) leaves its ``.reflectscan.lock`` with mode 0644: the kernel
    released the lock, but every other user's writer was refused with "Permission denied" for good.  (The test
    runs as one user: ``os.access`` says the file is not writable, as it says to the other user.)"""
    import fcntl

    from core.errors import InvalidInput
    from core.session import lock
    path = session_copy / lock.LOCK_FILE
    path.write_text("pid 1 on another-host, reflectscan estimate, since 2026-01-01 00:00:00\n")
    foreign = [os.stat(path).st_ino]
    real_open = os.open

    def is_foreign(p) -> bool:
        return Path(p) == path and os.path.exists(path) and os.stat(path).st_ino == foreign[0]

    def open_(p, flags, *a):      # as for the other user: that file opens for reading only
        if is_foreign(p) and flags & (os.O_RDWR | os.O_WRONLY):
            raise PermissionError(13, "Permission denied", str(p))
        return real_open(p, flags, *a)

    monkeypatch.setattr(lock.os, "open", open_)
    monkeypatch.setattr(lock.os, "access", lambda p, mode: not is_foreign(p))
    ran = cli(["select", str(session_copy), "--th1", "30"])
    assert ran.code == 0, ran.err
    assert not path.exists()
    path.write_text("pid 1 on another-host, reflectscan estimate, since 2026-01-01 00:00:00\n")
    foreign[0] = os.stat(path).st_ino
    fd = os.open(path, os.O_RDONLY)
    try:        # its holder runs: the writer is refused, naming it, and the file stays
        fcntl.flock(fd, fcntl.LOCK_EX)
        with pytest.raises(InvalidInput, match="in use by another writer \\(pid 1 on another-host"):
            SessionLock(session_copy, "test").acquire()
    finally:
        os.close(fd)
    assert path.exists()
