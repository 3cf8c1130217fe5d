"""Live light selection: the greedy steps shown one at a time, step / run / stop.

The prediction (normals, range mesh, shadows: :func:`core.selection.select_session`)
runs once per range scan in a worker; the greedy selection
(:func:`core.selection.greedy`) then runs in another worker, gated so that
it advances one step per :meth:`SelectionController.step` or continuously
with a short pace after :meth:`SelectionController.run`.  Changing the
thresholds re-classifies the prediction (no ray is cast again,
:meth:`core.selection.Measurability.with_thresholds`) and re-runs at once.
"""

from __future__ import annotations

import logging
from collections.abc import Generator
from dataclasses import replace
from typing import Any

from PySide6.QtCore import QObject, Signal

from app.gone import gone
from app.jobs import Jobs
from app.live_selection import Gate, Reference, live_greedy
from app.notify import Notifier
from core.errors import Cancelled, InvalidSession, ReflectScanError
from core.progress import Progress
from core.selection import (
    NORMAL_WINDOW,
    TH1_DEG,
    TH2_DEG,
    TR,
    Selection,
    SessionSelection,
    Step,
    check_normal_window,
    check_thresholds,
    select_session,
)
from core.session import Session
from core.session.lock import SessionLock, clean_stale
from core.textlist import names

log = logging.getLogger("reflectscan.app")


def range_mtime(session: Session | None) -> float | None:
    """When the session's range image (the one its manifest names) was written; None without one."""
    if session is None:
        return None
    try:
        return session.path_of(session.manifest.get("range", "range.exr")).stat().st_mtime
    except (OSError, InvalidSession):
        return None


class SelectionController(QObject):
    """Thresholds, excluded lights and the live greedy selection of the current session.

    Signals
    -------
    reference(Reference) : a new run starts; what all candidates give.
    step(Step) : one light was chosen.
    steps_replaced(list) : the steps shown so far were replaced at once (the kept
        lights, after the ones not needed were dropped; none: another session).
    finished(Selection) : the run ended (``selection.json`` is written).
    excluded_changed(set) : the lights excluded by hand.
    unreachable_changed(frozenset) : the candidates the light mover cannot reach (drawn apart, never chosen).
    thresholds_changed(float, float, float) : th1, th2 (degrees) and tr.
    """

    reference = Signal(object)
    step = Signal(object)
    steps_replaced = Signal(object)
    finished = Signal(object)
    excluded_changed = Signal(object)
    unreachable_changed = Signal(object)
    thresholds_changed = Signal(float, float, float)

    def __init__(self, jobs: Jobs, notifier: Notifier, *, pace_s: float = 0.05, parent: QObject | None = None):
        super().__init__(parent)
        self.jobs = jobs
        self.notifier = notifier
        self.pace_s = pace_s
        self.session: Session | None = None
        self.prediction: SessionSelection | None = None
        self.th1, self.th2, self.tr = TH1_DEG, TH2_DEG, TR
        self.prune = True
        self.normal_window = NORMAL_WINDOW
        self.excluded: set[int] = set()
        self.unreachable: frozenset[int] = frozenset()    # outside the light mover's travel: never chosen
        self.steps: list[Step] = []
        self.saved: dict[str, Any] | None = None      # the session's selection.json, until a run replaces it
        self.selection: Selection | None = None
        self.ref: Reference | None = None
        self._gate: Gate | None = None
        self._then: str | None = None
        self._restart: str | None = None
        self._repredict = False
        self._told: tuple[object, frozenset[int]] | None = None   # the saved lights out of travel last logged
        jobs.running.connect(self._job_running)

    # -------------------------------------------------------------- state
    @property
    def lights(self) -> list[int]:
        """The lights chosen so far, in selection order (before any run: those of the session's ``selection.json``)."""
        if self.steps or self.saved is None:
            return [s.light for s in self.steps]
        return [int(x) for x in self.saved["lights"]]

    def set_session(self, session: Session | None) -> None:
        """Use ``session``; its range scan is predicted on the next step or run.

        The same folder again (reopened after a capture) keeps the prediction and the steps.
        """
        mtime = range_mtime(session)
        if session is not None and self.session is not None and session.root == self.session.root \
                and mtime == getattr(self, "_range_mtime", None):
            self.session = session
            return
        self.stop()
        self._range_mtime = mtime
        if self.prediction is not None:
            self.prediction.mesh.close()
        self.session, self.prediction = session, None
        self.steps, self.selection = [], None
        try:
            prev = session.selection() if session is not None else None
        except InvalidSession as e:             # the session is usable: start without its previous selection
            self.notifier.report(InvalidSession(e.path, f"{e.problem}; the selection starts without it "
                                                        "(a selection run writes it anew)"))
            prev = None
        # another session: the views drop the last one's steps and exclusions (its coverage, its result line
        # and its excluded lights had stayed, and the exclusions were applied to the next session's run)
        self.excluded = set(int(x) for x in prev.get("excluded", [])) if prev is not None else set()
        self.saved = prev if prev is not None and prev["lights"] else None   # shown (it was not) until a run
        self.excluded_changed.emit(set(self.excluded))
        self.steps_replaced.emit([])
        self._tell_saved_unreachable()

    def saved_unreachable(self) -> list[int]:
        """The lights of the shown saved selection (``selection.json``) the light mover cannot reach, in its order."""
        return [x for x in self.lights if x in self.unreachable] if not self.steps and self.saved else []

    def _tell_saved_unreachable(self) -> None:
        """Say once in the log (per session and set of lights) that the saved selection names lights out of travel."""
        out = self.saved_unreachable()
        key = (self.session.root if self.session is not None else None, frozenset(out))
        if out and key != self._told:
            log.warning("the saved selection names light(s) %s outside the mover's travel: Capture selected "
                        "refuses them; run the selection to choose lights the mover reaches", names(out))
        self._told = key if out else self._told

    def set_thresholds(self, th1: float, th2: float, tr: float) -> bool:
        """Change the thresholds; re-run at once if a selection was shown. False (and a message) if invalid."""
        try:
            check_thresholds(th1, th2, tr)
        except Exception as e:
            self.notifier.report(e)
            return False
        if (th1, th2, tr) == (self.th1, self.th2, self.tr):
            return True
        self.th1, self.th2, self.tr = float(th1), float(th2), float(tr)
        self.thresholds_changed.emit(self.th1, self.th2, self.tr)
        self._rerun()
        return True

    def set_normal_window(self, w: int | str) -> bool:
        """Fit the normals over ``w`` x ``w`` pixels (odd, or ``"auto"``); predicts again.

        False (and a message) if invalid.
        """
        try:
            check_normal_window(w)
        except Exception as e:
            self.notifier.report(e)
            return False
        w = w if w == "auto" else int(w)
        if w == self.normal_window:
            return True
        self.normal_window = w
        busy = self.jobs.busy("selection") or self.jobs.busy("predict")
        shown = bool(self.steps) or busy
        if self.prediction is not None:
            self.prediction.mesh.close()
        self.prediction = None
        if busy:
            self._repredict = True          # predicts again once the running job has stopped
            self._restart = None
            self.stop()
        elif shown and self.session is not None:
            self._go("run")
        return True

    def set_prune(self, on: bool) -> None:
        """Drop (or keep) the lights the stopping rule no longer needs at the end; re-run at once."""
        if bool(on) != self.prune:
            self.prune = bool(on)
            self._rerun()

    def follow_mover(self, devices: Any) -> None:
        """Never choose what the light mover of ``devices`` (RigController) cannot reach, as its devices change."""
        def update() -> None:
            if (out := frozenset(getattr(devices.mover, "unreachable", ()))) != self.unreachable:
                self.unreachable = out
                self.unreachable_changed.emit(out)
                self._tell_saved_unreachable()
                self._rerun()
        devices.devices_changed.connect(update)
        update()

    def toggle_excluded(self, light: int) -> None:
        """Exclude candidate ``light`` by hand (or include it again); re-run at once."""
        self.excluded ^= {int(light)}
        self.excluded_changed.emit(set(self.excluded))
        self._rerun()

    def _rerun(self) -> None:
        if self.jobs.busy("selection"):
            self._restart = "run"
            self.stop()
        elif self.steps and self.prediction is not None:
            self.run()

    # ------------------------------------------------------------ control
    def run(self) -> None:
        """Run the selection to its end, one step every ``pace_s`` seconds."""
        self._go("run")

    def step_once(self) -> None:
        """Take one more greedy step (starting a new run if none is in progress)."""
        self._go("step")

    def stop(self) -> None:
        """Stop the run in progress; the steps shown so far stay."""
        self.jobs.cancel("predict")
        self.jobs.cancel("selection")

    def _go(self, mode: str) -> None:
        if self.session is None:
            from core.errors import InvalidInput
            self.notifier.report(InvalidInput("no range scan yet: scan the object or open a session first"))
            return
        if self.jobs.busy("selection") and self._gate is not None:
            self._gate.run() if mode == "run" else self._gate.step()
            return
        if self.jobs.busy("predict"):
            self._then = mode
            return
        if self.prediction is None:
            self._then = mode
            asked = self.normal_window
            self.jobs.start("predict", self._predict, self.session, asked,
                            on_result=lambda result: self._predicted(result, asked), on_error=self._error)
            return
        self._start(mode)

    @staticmethod
    def _predict(session: Session, w: int | str = NORMAL_WINDOW) -> Generator[Progress, None, SessionSelection]:
        job = select_session(session, normal_window=w)
        while True:
            try:
                item = next(job)
            except StopIteration as done:
                return done.value
            if isinstance(item, Progress) and item.stage != "selection":
                yield item

    def _predicted(self, result: SessionSelection, asked: int | str) -> None:
        if asked != self.normal_window:                      # the window changed while predicting
            result.mesh.close()
            return
        if result.window_choice is not None:
            c = result.window_choice
            log.info("normal window %d (auto: range noise %.3f mm, normals scatter %.2f deg)",
                     result.normal_window, c.range_noise_mm, c.normal_noise_deg)
        self.prediction = result
        mode, self._then = self._then or "run", None
        self._start(mode)

    def _start(self, mode: str) -> None:
        assert self.prediction is not None
        meas = self.prediction.measurability.with_thresholds(self.th1, self.th2)
        self.steps, self.selection, self.saved = [], None, None
        self._gate = gate = Gate(self.pace_s)
        gate.run() if mode == "run" else gate.step()
        self.jobs.start("selection", live_greedy, meas, self.tr, self.excluded | self.unreachable, gate, self.prune,
                        on_item=self._item, on_result=self._done, on_error=self._error,
                        on_cancel=gate.release)

    def _item(self, item: Any) -> None:
        if isinstance(item, Reference):
            self.ref = item
            self.reference.emit(item)
        else:
            self.steps.append(item)
            log.info("selection step %d: light %d for %s (+%d px): diffuse %.1f %%, specular %.1f %%",
                     item.number, item.light, item.purpose, item.gain, 100 * item.diffuse_ratio,
                     100 * item.specular_ratio)
            self.step.emit(item)

    def _done(self, selection: Selection) -> None:
        self.selection = selection
        if selection.pruned:
            # the views show the kept lights, counted in their order, in one go
            log.info("dropped light(s) %s: not needed once the stopping rule was met", names(selection.pruned))
            self.steps = list(selection.steps)
            self.steps_replaced.emit(list(self.steps))
        if self.session is not None and self.prediction is not None:
            p = self.prediction
            meas = p.measurability.with_thresholds(self.th1, self.th2).without(self.excluded | self.unreachable)
            d = replace(p, selection=selection, measurability=meas).to_json()
            d["excluded"] = sorted(self.excluded | self.unreachable)
            try:       # under the writer lock: a select or estimate of the same folder may be running
                if (problem := gone(self.session, "the selection is shown, not written")) is not None:
                    raise problem
                with SessionLock(self.session.root, "the window's selection"):
                    clean_stale(self.session.root)
                    self.session.write_selection(d)
            except ReflectScanError as e:
                self.notifier.report(e)
            else:
                log.info("selected %d light(s) %s; wrote %s", len(selection.steps), names(selection.lights),
                         self.session.root / "selection.json")
        self.finished.emit(selection)

    def _error(self, exc: BaseException) -> None:
        if not (isinstance(exc, Cancelled) and (self._restart or self._repredict)):
            self.notifier.report(exc)

    def _job_running(self, kind: str, on: bool) -> None:
        # a re-run asked for while the selection job was still running starts once that job is gone
        # (its "returned" / "errored" arrive before it ends, so they cannot start the next one)
        if kind in ("selection", "predict") and not on and self._repredict \
                and not (self.jobs.busy("selection") or self.jobs.busy("predict")):
            self._repredict = False
            self._go("run")
            return
        if kind == "selection" and not on and self._restart:
            mode, self._restart = self._restart, None
            self._start(mode)
