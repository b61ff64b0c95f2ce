"""Small widgets tuned for a window whose 3D view is an OpenGL widget (every repaint composites the window)."""
from __future__ import annotations

from PySide6.QtWidgets import QProgressBar


class ProgressBar(QProgressBar):
    """A QProgressBar that repaints with the next batch of updates: QProgressBar.setValue repaints at once, and
    with an OpenGL widget in the window each immediate repaint composites the whole window (~15 ms in software)."""

    def setValue(self, value: int) -> None:  # noqa: N802 (Qt's name)
        if value == self.value():
            return
        self.setUpdatesEnabled(False)
        try:
            super().setValue(value)
        finally:
            self.setUpdatesEnabled(True)
        self.update()
