"""The estimation controller alone (no window): the maps it shows, a run, cancel, refusals, bad folders."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.estimation_controller import EstimationController
from core.estimation import estimate_job, inspection_job, result_maps
from core.progress import run
from core.session import Session
from core.sim import simulate_session

TIMEOUT = 60000
LIGHTS = [2, 3, 26, 27, 14, 44, 45, 15]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: Any) -> Path:
    """A 64 x 32 duck with eight textures and its ground truth, not estimated (built once; tests copy it)."""
    folder = tmp_path_factory.mktemp("est") / "duck"
    simulate_session(folder, "duck", size=(64, 32), lights=LIGHTS, interreflection=False)
    return folder


@pytest.fixture
def duck(simulated: Path, tmp_path: Path) -> Path:
    shutil.copytree(simulated, tmp_path / "duck")
    return tmp_path / "duck"


@pytest.fixture
def ctl(jobs_notifier: Any) -> EstimationController:
    return EstimationController(*jobs_notifier)


def ended(qtbot: Any, ctl: EstimationController, kind: str, start: Any) -> None:
    with qtbot.waitSignal(ctl.jobs.running, timeout=TIMEOUT, check_params_cb=lambda k, on: k == kind and not on):
        start()


def read(qtbot: Any, ctl: EstimationController) -> None:
    """Wait until the maps asked for are read (the ``maps`` job)."""
    qtbot.waitUntil(lambda: not ctl.jobs.busy("maps"), timeout=TIMEOUT)


def test_a_session_without_results_shows_the_ground_truth_then_its_inspection(qtbot: Any, ctl: Any,
                                                                              duck: Path) -> None:
    folders: list[list[str]] = []
    ctl.folders_changed.connect(folders.append)
    ctl.set_session(Session.open(duck))
    assert folders == [["ground_truth"]] and ctl.results == "ground_truth"
    read(qtbot, ctl)
    truth = result_maps(Session.open(duck), "ground_truth")
    np.testing.assert_array_equal(ctl.maps["albedo"], truth["albedo"])
    qtbot.waitUntil(lambda: ctl.inspection is not None, timeout=TIMEOUT)       # the classification job
    insp = run(inspection_job(Session.open(duck), "ground_truth", truth))
    np.testing.assert_array_equal(ctl.maps["specular count"], insp.specular_count)
    h, k = np.argwhere(insp.specular_count >= 1)[0]
    assert ctl.pixel(h, k).kinds == insp.pixel(h, k).kinds
    values = ctl.values_at(h, k)
    assert values["albedo"] == pytest.approx(tuple(truth["albedo"][h, k]))
    assert ctl.values_at(-1, 0) == {} and ctl.pixel(10_000, 0) is None


def test_a_run_shows_partial_maps_then_the_files(qtbot: Any, ctl: Any, duck: Path) -> None:
    ctl.set_session(Session.open(duck))
    read(qtbot, ctl)
    seen: list[tuple[bool, list[str]]] = []
    ctl.maps_changed.connect(lambda m: seen.append((ctl.jobs.busy("estimate"), sorted(m))))
    with qtbot.waitSignal(ctl.finished, timeout=TIMEOUT) as done:
        assert ctl.run("conventional", "est", th1_deg=22.0)
    assert not ctl.notifier.history, ctl.notifier.history
    live = [names for running, names in seen if running]
    assert live[0] == ["albedo"] and ["Ks", "albedo", "sigma", "status"] in live
    assert done.args[0].folder == duck / "est" and done.args[0].summary["thresholds"]["th1_deg"] == 22.0
    assert ctl.results == "est" and "est" in ctl.folders()
    files = result_maps(Session.open(duck), "est")
    for name in ("albedo", "Ks", "sigma", "status"):
        np.testing.assert_array_equal(ctl.maps[name], files[name])


def test_a_run_on_noisy_textures_says_so_in_the_log(qtbot: Any, ctl: Any, tmp_path: Path, caplog: Any) -> None:
    """The textures' noise (sensor noise 0.05 on values of about 0.2) raised the share a lobe must reach."""
    noisy = simulate_session(tmp_path / "noisy", "duck", size=(64, 32), lights=LIGHTS, interreflection=False,
                             noise=0.05).root
    ctl.set_session(Session.open(noisy))
    read(qtbot, ctl)
    with caplog.at_level("INFO", logger="reflectscan.app"), qtbot.waitSignal(ctl.finished, timeout=TIMEOUT) as done:
        assert ctl.run("conventional", "est")
    share = done.args[0].summary["texture_noise"]["lobe_share"]
    said = [r.getMessage() for r in caplog.records if "textures are noisy" in r.getMessage()]
    assert share > 0.1 and len(said) == 1 and f"reach {100 * share:.0f} % of the diffuse" in said[0], said


def test_cancel_keeps_the_previous_results_and_says_so_once(qtbot: Any, ctl: Any, duck: Path) -> None:
    run(estimate_job(Session.open(duck), "conventional", use_cache=False))   # no form-factor cache
    before = {p.name: p.read_bytes() for p in (duck / "results").iterdir() if p.is_file()}
    ctl.set_session(Session.open(duck))
    with qtbot.waitSignal(ctl.jobs.progress, timeout=TIMEOUT,
                          check_params_cb=lambda k, stage, d, t: k == "estimate" and stage == "form factors"):
        assert ctl.run("radiosity")
    ended(qtbot, ctl, "estimate", ctl.cancel)
    read(qtbot, ctl)
    cancelled = [p for p in ctl.notifier.history if p.cancelled]
    assert len(cancelled) == 1 and len(ctl.notifier.history) == 1
    assert {p.name: p.read_bytes() for p in (duck / "results").iterdir() if p.is_file()} == before
    np.testing.assert_array_equal(ctl.maps["albedo"], result_maps(Session.open(duck))["albedo"])
    assert not [p for p in duck.iterdir() if p.name.startswith(".tmp-")]


def test_refusals_are_one_message_and_start_nothing(qtbot: Any, ctl: Any, duck: Path) -> None:
    assert not ctl.run() and not ctl.compute_residuals()
    assert [p.message for p in ctl.notifier.history] == [
        "no session: scan and capture, or open a session first",
        "no results to compare with the captures: estimate first"]
    ctl.set_session(Session.open(duck))
    with qtbot.waitSignal(ctl.jobs.running, timeout=TIMEOUT, check_params_cb=lambda k, on: k == "estimate"):
        assert ctl.run("conventional")
    assert not ctl.run("conventional")
    assert ctl.notifier.history[-1].message == "cannot estimate now: the estimate job is running"
    ctl.jobs.cancel("estimate")
    qtbot.waitUntil(lambda: not ctl.jobs.busy("estimate"), timeout=TIMEOUT)
    assert ctl.notifier.history[-1].cancelled and len(ctl.notifier.history) == 4


def test_an_unreadable_map_is_one_message_naming_the_file_and_shows_nothing(qtbot: Any, ctl: Any,
                                                                           duck: Path) -> None:
    run(estimate_job(Session.open(duck), "conventional"))
    (duck / "results" / "albedo.exr").write_bytes(b"not an image")
    ctl.set_session(Session.open(duck))
    read(qtbot, ctl)
    assert len(ctl.notifier.history) == 1 and "albedo.exr" in ctl.notifier.history[0].message
    assert ctl.maps == {} and ctl.results == "results"
    assert ctl.show_folder("ground_truth")
    read(qtbot, ctl)
    assert "albedo" in ctl.maps


def test_maps_made_elsewhere_are_shown_and_inspected(qtbot: Any, ctl: Any, duck: Path) -> None:
    """A results folder holding only an albedo map (no status, no estimation.json) opens and is inspected."""
    s = Session.open(duck)
    s.write_selection({"lights": [2, 3, 5]})                    # 5 was never captured
    other = s.maps("elsewhere")
    other.folder.mkdir()
    other.write(albedo=np.where(s.valid[..., None], np.full(3, 0.5), np.nan).astype(np.float32))
    shutil.rmtree(duck / "ground_truth")
    ctl.set_session(Session.open(duck))
    read(qtbot, ctl)
    assert ctl.results == "elsewhere" and set(ctl.maps) == {"albedo"}
    qtbot.waitUntil(lambda: ctl.inspection is not None, timeout=TIMEOUT)
    assert not ctl.notifier.history, ctl.notifier.history
    assert ctl.inspection.lights == sorted(LIGHTS)
    obs = ctl.pixel(*np.argwhere(s.valid)[0])
    assert obs is not None and obs.status == 0 and np.isnan(obs.sigma) and obs.curve.size == 0


def test_the_difference_map_is_the_sum_of_the_albedo_differences(qtbot: Any, ctl: Any, duck: Path) -> None:
    run(estimate_job(Session.open(duck), "conventional"))
    ctl.set_session(Session.open(duck))
    assert ctl.show_difference("results", "ground_truth")
    read(qtbot, ctl)
    s = Session.open(duck)
    want = np.abs(s.maps().albedo - s.maps("ground_truth").albedo).sum(-1)
    np.testing.assert_allclose(ctl.maps["difference results - ground_truth"], want, rtol=1e-6)
    assert ctl.show_difference("results", "nowhere")
    read(qtbot, ctl)            # one message; the maps again without the difference
    assert len(ctl.notifier.history) == 1 and ctl.difference is None and "albedo" in ctl.maps


def test_maps_a_run_queued_before_another_session_opened_do_not_land_in_it(qtbot: Any, ctl: Any, duck: Path,
                                                                          tmp_path: Path, monkeypatch: Any) -> None:
    """Opening a session cancels the running estimation, but what its worker had yielded was still delivered:
    its albedo was shown as the new session's."""
    import threading

    from app import estimation_controller as ec
    gate = threading.Event()

    def fake(job: Any) -> Any:                     # the first session's albedo, yielded once the gate opens
        job.close()
        gate.wait(10)
        yield ec.Partial("diffuse", {"albedo": np.full((32, 64, 3), 7.0, np.float32)})
        return None
    monkeypatch.setattr(ec, "with_partials", fake)
    other = tmp_path / "other"
    shutil.copytree(duck, other)
    ctl.set_session(Session.open(duck))
    assert ctl.run("conventional")
    ctl.set_session(Session.open(other))
    shown: list[dict] = []
    ctl.maps_changed.connect(shown.append)
    gate.set()
    qtbot.waitUntil(lambda: not ctl.jobs.busy("estimate"), timeout=TIMEOUT)
    read(qtbot, ctl)
    assert not [m for m in shown if "albedo" in m and np.nanmax(m["albedo"]) == 7.0]
    np.testing.assert_array_equal(ctl.maps["albedo"], result_maps(Session.open(other), "ground_truth")["albedo"])
    assert ctl.session.root == other and [p.cancelled for p in ctl.notifier.history] == [True]
