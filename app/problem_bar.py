"""The problem bar above the 3-D view: the notifier's message and the actions it offers (reconnect, re-home, resume)."""

from __future__ import annotations

from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QWidget

from app.notify import Notifier, Problem
from app.rig_controller import RigController

ERROR_BG, CANCELLED_BG = "#5a1e1e", "#4a4a4a"      # the problem bar's background: an error, a cancel


class ProblemBar(QWidget):
    """One message and its next steps, above the 3-D view; hidden when there is nothing to say."""

    def __init__(self, notifier: Notifier, rig: RigController, parent: QWidget | None = None):
        super().__init__(parent)
        self.rig = rig
        lay = QHBoxLayout(self)
        self.text = QLabel()
        self.text.setWordWrap(True)
        lay.addWidget(self.text, 1)
        self.buttons = {"reconnect": QPushButton("Reconnect"), "home": QPushButton("Re-home"),
                        "resume": QPushButton("Resume")}
        for b in self.buttons.values():
            lay.addWidget(b)
        self.dismiss = QPushButton("Dismiss")
        lay.addWidget(self.dismiss)
        self.buttons["home"].clicked.connect(lambda: (self.hide(), rig.home()))
        self.buttons["resume"].clicked.connect(lambda: (self.hide(), rig.resume()))
        self.dismiss.clicked.connect(self.hide)
        notifier.problem.connect(self.show_problem)
        self.problem: Problem | None = None
        self.hide()

    def show_problem(self, p: Problem) -> None:
        """Show ``p``: red for an error, grey for a job the operator cancelled (it was red, as a failure)."""
        self.problem = p
        self.text.setText(p.message)
        self.setStyleSheet(f"background: {CANCELLED_BG if p.cancelled else ERROR_BG}; color: #ffe8e8;")
        for name, b in self.buttons.items():
            b.setVisible(name in p.actions)
        self.show()
