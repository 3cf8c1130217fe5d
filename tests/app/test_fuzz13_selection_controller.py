"""fuzz13: the window's writers take the session's writer lock, as every command does.

The window's selection wrote ``selection.json`` (and retired ``selection/``) without the lock: a ``select`` or an
``estimate`` of the same folder running beside the window was not told, and its clean-up could remove the stage
the window was writing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from app.selection_controller import SelectionController
from core.session import Session
from core.session.lock import SessionLock
from tests.app.conftest import range_only_duck

TIMEOUT = 20000


@pytest.fixture
def sel(jobs_notifier: Any, tmp_path: Path) -> SelectionController:
    """A selection controller on a 32 x 16 duck with its range scan only, stepping without a pause."""
    jobs, notifier = jobs_notifier
    c = SelectionController(jobs, notifier, pace_s=0.0)
    c.set_session(Session.open(range_only_duck(tmp_path / "duck", size=(32, 16))))
    return c


def test_the_windows_selection_is_refused_while_another_writer_holds_the_session(qtbot: Any, sel: Any,
                                                                                  jobs_notifier: Any) -> None:
    _, notifier = jobs_notifier
    root: Path = sel.session.root
    (root / "selection.json").write_text(json.dumps({"lights": [3]}))
    with SessionLock(root, "reflectscan estimate"):
        with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
            sel.run()
        qtbot.waitUntil(lambda: not sel.jobs.busy(), timeout=TIMEOUT)
    assert json.loads((root / "selection.json").read_text()) == {"lights": [3]}
    assert len(notifier.history) == 1
    assert "in use by another writer (pid" in notifier.history[0].message
    assert "reflectscan estimate" in notifier.history[0].message
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):      # once it is free, the selection is written
        sel.run()
    qtbot.waitUntil(lambda: not sel.jobs.busy(), timeout=TIMEOUT)
    assert json.loads((root / "selection.json").read_text())["lights"] == sel.lights
