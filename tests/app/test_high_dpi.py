"""The window at QT_SCALE_FACTOR=2 (a high-DPI screen) and 1024 x 700: it keeps its size, no side panel is cut
across and the curves' titles fit.  QT_SCALE_FACTOR is read when the QApplication starts: a child process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = r'''
import json, sys
from pathlib import Path
from PySide6.QtCore import QSettings, QTimer
from PySide6.QtWidgets import QApplication
app = QApplication(sys.argv[:1])
from app.layout import Scrolled
from app.main import build
from core.sim import simulate_session
tmp = Path(sys.argv[1])
simulate_session(tmp / "duck", "duck", size=(64, 32), lights="none", interreflection=False)
win = build(None, None, settings=QSettings(str(tmp / "s.ini"), QSettings.Format.IniFormat),
            session_root=tmp / "sessions", pace_s=0.0)
win.resize(1024, 700)
win.show()
win.open_session(tmp / "duck")
win.selection.finished.connect(lambda _: QTimer.singleShot(300, report))
QTimer.singleShot(1500, win.selection.run)
QTimer.singleShot(60000, app.quit)

def report():
    win.docks["coverage"].raise_()
    app.processEvents()
    cut = [n for n, d in win.docks.items() if isinstance(d.widget(), Scrolled) and d.isVisible()
           and d.widget().widget().width() < d.widget().widget().minimumSizeHint().width()]
    titles = [c.title_rect().right() < c.width() and c._to_px(0, 1.0).y() > c.title_rect().bottom()
              for c in (win.coverage.diffuse_curve, win.coverage.specular_curve)]
    print(json.dumps({"dpr": win.devicePixelRatioF(), "size": list(win.size().toTuple()), "cut": cut,
                      "titles": titles, "view": list(win.view.size().toTuple()),
                      "lights": win.selection.lights}))
    win.close()
    app.quit()

app.exec()
'''


def test_the_window_at_scale_2_and_1024_x_700(tmp_path: Path) -> None:
    env = {**os.environ, "QT_SCALE_FACTOR": "2", "QT_QPA_PLATFORM": "offscreen", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=120)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    assert out.returncode == 0 and lines, out.stderr[-2000:]
    got = json.loads(lines[-1])
    assert got["dpr"] == 2.0 and got["size"] == [1024, 700] and got["lights"], got
    assert got["cut"] == [] and got["titles"] == [True, True], got
    assert got["view"][0] >= 250, got
