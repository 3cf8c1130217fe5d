"""Save as (core.session.opening.copy_job): a copy that is stopped or refused leaves no half session."""

from __future__ import annotations

import pytest

from core.errors import InvalidInput
from core.progress import run
from core.session import Session, copy_job
from core.sim import simulate_session


@pytest.fixture(scope="module")
def src(tmp_path_factory):
    return simulate_session(tmp_path_factory.mktemp("copy") / "s", "duck", size=(32, 16), lights=[0, 1]).root


def test_a_copy_is_the_whole_session(src, tmp_path):
    (tmp_path / "empty").mkdir()
    for dest in (tmp_path / "new" / "deeper", tmp_path / "empty"):
        assert run(copy_job(src, dest)) == dest
        assert Session.open(dest).lights == Session.open(src).lights
        copied = sorted(p.relative_to(dest) for p in dest.rglob("*"))
        assert copied == sorted(p.relative_to(src) for p in src.rglob("*"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "new"]


def test_a_copy_stopped_midway_leaves_nothing(src, tmp_path):
    dest = tmp_path / "copy"
    job = copy_job(src, dest)
    for _ in range(3):
        next(job)
    job.close()                                    # what a cancel does between steps
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", ["file", "full folder"])
def test_a_copy_onto_a_file_or_a_full_folder_is_refused(src, tmp_path, kind):
    dest = tmp_path / "d"
    if kind == "file":
        dest.write_text("mine")
    else:
        dest.mkdir()
        (dest / "mine.txt").write_text("mine")
    with pytest.raises(InvalidInput, match=str(dest)):
        run(copy_job(src, dest))
    assert sorted(p.name for p in tmp_path.rglob("*")) == (["d"] if kind == "file" else ["d", "mine.txt"])


def test_what_a_killed_copy_left_goes_with_the_next_copy(src, tmp_path):
    """A save-as killed mid-copy (SIGKILL: no clean-up) left its hidden stage, a partial session, for good."""
    import socket
    import subprocess
    p = subprocess.Popen(["true"])
    p.wait()
    stale = tmp_path / f".tmp-saveas-{p.pid}@{socket.gethostname()}-abcd_123"
    stale.mkdir()
    (stale / "session.json").write_text("{}")
    run(copy_job(src, tmp_path / "copy"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy"]
