"""Start the Qt workbench: one QApplication, one main window, optional screenshot-and-exit for automation."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in ("win32", "darwin")


def run_gui(path: str | None = None, screenshot: str | None = None, exit_after: bool = False,
            delay_ms: int = 1500, panel: str | None = None) -> int:
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from workbench.gui.main_window import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("Head Shop")
    app.setOrganizationName("Head Shop")
    window = MainWindow()
    window.resize(1600, 1000)
    window.show()
    window.files.open(path or "reference")
    if not (screenshot or exit_after):          # people, not automation: offer what a crash left behind
        QTimer.singleShot(0, window.files.offer_recovery)
    if panel:
        window.raise_panel(panel)
    result = {"rc": 0}
    if screenshot:
        def shoot():
            try:
                window.save_screenshot(Path(screenshot))
                print(f"headshop gui: screenshot written to {screenshot}")
            except Exception as exc:  # report, do not hang the automation
                print(f"headshop gui: error: cannot write the screenshot: {exc}", file=sys.stderr)
                result["rc"] = 1
            if exit_after:
                window.discard_changes_and_close()
        QTimer.singleShot(delay_ms, shoot)
    elif exit_after:
        QTimer.singleShot(delay_ms, window.discard_changes_and_close)
    app.exec()
    return result["rc"]
