"""The estimation controller (no window) and what the shown maps rest on: maps copied from another session are
one message and not shown (a new estimate still works), stale maps are shown with a notice, maps without a
record as before, and a results folder that goes while shown is one message."""

from __future__ import annotations

import json
import shutil
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.estimation_controller import EstimationController
from core.session import Session, provenance

TIMEOUT = 60000


@pytest.fixture
def ctl(jobs_notifier: Any) -> EstimationController:
    return EstimationController(*jobs_notifier)


def shown(qtbot: Any, ctl: EstimationController, session: Session) -> None:
    ctl.set_session(session)
    qtbot.waitUntil(lambda: not ctl.jobs.busy("maps"), timeout=TIMEOUT)


def messages(ctl: EstimationController) -> list[str]:
    return [p.message for p in ctl.notifier.history if not p.cancelled]


def test_maps_of_other_geometry_are_one_message_and_not_shown_and_estimate_still_works(
        qtbot: Any, ctl: Any, prov_copied: Path) -> None:
    session = Session.open(prov_copied)
    shown(qtbot, ctl, session)
    assert ctl.maps == {} and ctl.notice == ""
    assert len(messages(ctl)) == 1, messages(ctl)
    file = prov_copied / "results" / "estimation.json"
    assert messages(ctl)[0].startswith(f"{file}: these maps are of other geometry")
    ctl.show_folder("results")                    # asked again at once (another view, a refresh): not said again
    qtbot.waitUntil(lambda: not ctl.jobs.busy("maps"), timeout=TIMEOUT)
    assert len(messages(ctl)) == 1 and ctl.maps == {}
    with qtbot.waitSignal(ctl.finished, timeout=TIMEOUT):
        assert ctl.run("conventional", "results")
    qtbot.waitUntil(lambda: not ctl.jobs.busy("maps") and bool(ctl.maps), timeout=TIMEOUT)
    assert "albedo" in ctl.maps and len(messages(ctl)) == 1 and ctl.notice == ""


def test_stale_maps_are_shown_with_a_notice_naming_the_light(qtbot: Any, ctl: Any, prov_duck: Path) -> None:
    s = Session.open(prov_duck)
    s.add_texture(2, s.texture(2) * np.float32(1.02))
    notices: list[str] = []
    ctl.notice_changed.connect(notices.append)
    shown(qtbot, ctl, Session.open(prov_duck))
    assert "albedo" in ctl.maps and not messages(ctl)
    assert notices == [ctl.notice] and "light 2 re-captured" in ctl.notice
    assert ctl.notice.startswith(f"{prov_duck / 'results' / 'estimation.json'}: these maps are stale")
    ctl.show_folder("ground_truth")               # the ground truth is not stale: the notice goes
    qtbot.waitUntil(lambda: not ctl.jobs.busy("maps"), timeout=TIMEOUT)
    assert ctl.notice == "" and notices[-1] == ""


def test_maps_without_a_record_are_shown_as_before(qtbot: Any, ctl: Any, prov_copied: Path) -> None:
    p = prov_copied / "results" / "estimation.json"
    p.write_text(json.dumps({k: v for k, v in json.loads(p.read_text()).items() if k != "inputs"}))
    shown(qtbot, ctl, Session.open(prov_copied))
    assert "albedo" in ctl.maps and not messages(ctl) and ctl.notice == ""


def test_the_textures_are_hashed_in_the_worker_and_once(qtbot: Any, ctl: Any, prov_duck: Path,
                                                        monkeypatch: Any) -> None:
    """Hashing is the worker's (not the GUI thread's), and a file unchanged is hashed once (cached)."""
    threads: list[str] = []
    digest = provenance.hashlib.file_digest
    monkeypatch.setattr(provenance.hashlib, "file_digest",
                        lambda *a: threads.append(threading.current_thread().name) or digest(*a))
    provenance._cache.clear()
    session = Session.open(prov_duck)
    shown(qtbot, ctl, session)
    assert "albedo" in ctl.maps and len(threads) == 3          # range.exr and the two textures
    assert threading.main_thread().name not in threads
    ctl.show_folder("results")
    qtbot.waitUntil(lambda: not ctl.jobs.busy("maps"), timeout=TIMEOUT)
    assert len(threads) == 3


@pytest.mark.parametrize("how", ["removed", "a file"])
def test_a_results_folder_that_goes_while_shown_is_one_message(qtbot: Any, ctl: Any, prov_duck: Path, how: str) -> None:
    shown(qtbot, ctl, Session.open(prov_duck))
    assert "albedo" in ctl.maps
    shutil.rmtree(prov_duck / "results")
    if how == "a file":
        (prov_duck / "results").write_text("not a folder\n")
    ctl.show_folder("results")
    qtbot.waitUntil(lambda: not ctl.jobs.busy("maps"), timeout=TIMEOUT)
    assert ctl.maps == {} and len(messages(ctl)) == 1, messages(ctl)
    assert messages(ctl)[0].startswith(f"{prov_duck / 'results'}: ") and "no longer shown" in messages(ctl)[0]
    assert ("is gone" if how == "removed" else "is a file") in messages(ctl)[0]
    ctl.show_folder("results")                    # still gone: said once, not at every refresh
    qtbot.waitUntil(lambda: not ctl.jobs.busy("maps"), timeout=TIMEOUT)
    assert len(messages(ctl)) == 1


def test_a_results_folder_removed_while_the_inspector_reads_it_is_one_message(qtbot: Any, ctl: Any, prov_duck: Path,
                                                                               monkeypatch: Any) -> None:
    """The folder removed while the inspector's job (started once the maps show) still read it: two messages,
    "estimation.json: estimation summary is missing" and "results: is gone" (seen once in CI, a race of the
    test above).  Now the inspector's failure reads the maps again, which say it once."""
    import app.pixel_inspection as ec
    gate, real = threading.Event(), ec.inspection_job

    def held(*a: Any, **kw: Any) -> Any:
        assert gate.wait(30.0)
        return (yield from real(*a, **kw))

    monkeypatch.setattr(ec, "inspection_job", held)
    # the race's window: read_summary saw estimation.json (os.path.lexists), then rmtree took it before the read
    from core.estimation import inspect as inspect_module
    from core.session import jsonio
    monkeypatch.setattr(inspect_module, "read_summary",
                        lambda folder: jsonio.load(Path(folder) / "estimation.json", "estimation summary"))
    shown(qtbot, ctl, Session.open(prov_duck))
    assert "albedo" in ctl.maps and ctl.jobs.busy("inspect")
    shutil.rmtree(prov_duck / "results")
    gate.set()
    qtbot.waitUntil(lambda: not ctl.jobs.busy("inspect") and not ctl.jobs.busy("maps") and not ctl.maps,
                    timeout=TIMEOUT)
    assert len(messages(ctl)) == 1, messages(ctl)
    assert messages(ctl)[0].startswith(f"{prov_duck / 'results'}: is gone") and "no longer shown" in messages(ctl)[0]
