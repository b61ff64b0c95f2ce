"""The window's voice: the status line, the progress bar and error messages (never a modal wait under automation)."""
from __future__ import annotations

import os

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QMessageBox, QWidget

from workbench.gui.widgets import ProgressBar


class StatusMessages:
    """Owns the status line and the progress bar of the status bar; ``last_error`` is (title, text) of the last
    error shown. ``unattended`` (automation: --exit, tests) means no modal questions and nothing waits."""

    def __init__(self, parent: QWidget):
        self.parent = parent
        self.label = QLabel()
        self.progress = ProgressBar()
        self.progress.setMaximumWidth(260)
        self.progress.setValue(0)   # always shown: a bar appearing would resize, and re-render, the 3D view
        self.last_error: tuple[str, str] | None = None
        self.unattended = False
        self._error_box: QMessageBox | None = None

    @property
    def interactive(self) -> bool:
        """False under automation (HEADSHOP_NONINTERACTIVE=1, --exit): no modal questions, nothing waits."""
        return not (self.unattended or os.environ.get("HEADSHOP_NONINTERACTIVE") == "1")

    def status(self, text: str) -> None:
        self.label.setText(text)

    def show_progress(self, fraction: float | None, message: str = "") -> None:
        if fraction is None:
            self.progress.setValue(0)
        else:
            self.progress.setValue(int(round(100 * max(0.0, min(1.0, fraction)))))
        if message:
            self.status(message)

    def show_error(self, title: str, exc) -> None:
        text = str(exc) or type(exc).__name__
        self.status(f"{title}: {text.splitlines()[0]}")
        self.last_error = (title, text)
        if not self.interactive:
            return
        box = QMessageBox(QMessageBox.Warning, title, text, QMessageBox.Ok, self.parent)
        box.setWindowModality(Qt.WindowModal)
        box.open()
        self._error_box = box

    def ask(self, title: str, question: str) -> bool:
        """A yes/no question; under automation the answer is no."""
        return self.interactive and QMessageBox.question(self.parent, title, question) == QMessageBox.Yes
