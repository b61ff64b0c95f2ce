"""The main window, a shell: the 3D view in the middle, dockable panels around it, the menus and the status bar.

The case is the session's (workbench/document/session.py); opening and saving are CaseFiles', the landmarking
jobs Landmarking's, drawing the case CaseView's; each panel follows the case's events itself.
"""
from __future__ import annotations

import threading
import warnings
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QAction, QKeySequence, QUndoStack
from PySide6.QtWidgets import QApplication, QDockWidget, QFileDialog, QMainWindow, QMessageBox

from workbench import SOFTWARE_NAME, __version__
from workbench.core.errors import HeadShopError
from workbench.document import operations
from workbench.document.case import Case
from workbench.document.events import Event
from workbench.document.session import Session
from workbench.gui.case_files import CaseFiles
from workbench.gui.case_view import CaseView
from workbench.gui.landmarking import Landmarking
from workbench.gui.messages import StatusMessages
from workbench.gui.panels.aging import AgingPanel
from workbench.gui.panels.landmarks import LandmarkPanel
from workbench.gui.panels.norms import NormsPanel
from workbench.gui.panels.refinement import RefinementPanel
from workbench.gui.panels.simulation import SimulationPanel
from workbench.gui.panels.surgery import SurgeryPanel
from workbench.gui.turns import TurnQueue
from workbench.gui.undo import CaseEditor
from workbench.gui.viewer import HeadViewer
from workbench.gui.workers import one_numeric_thread, prepare_job_processes

# View ▸ Show …: the parts and overlays the menu toggles, and whether each is shown at start.
SHOWN_AT_START = (("scan", True), ("skin", True), ("skull", False), ("mandible", False), ("muscles", False),
                  ("eyes", True), ("teeth", True), ("tongue", True), ("landmarks", True), ("skull_landmarks", False),
                  ("labels", False), ("feature_mesh", False))
STANDARD_VIEWS = (("front", "Frontal", "1"), ("profile_right", "Profile (right side)", "2"),
                  ("profile_left", "Profile (left side)", "3"), ("three_quarter", "Three-quarter", "4"),
                  ("top", "Vertex (from above)", "5"))


class MainWindow(QMainWindow):
    def __init__(self):
        super().__init__()
        self._thread_limit = one_numeric_thread()
        prepare_job_processes()
        # the norm tables are parsed off the GUI thread now, not on the first head change (~0.2 s)
        threading.Thread(target=operations.warm_norms, name="warm-norms", daemon=True).start()
        self.session = Session()
        self.undo_stack = QUndoStack(self)
        self.messages = StatusMessages(self)
        self.statusBar().addWidget(self.messages.label, 1)
        self.statusBar().addPermanentWidget(self.messages.progress)
        self.editor = CaseEditor(self.session, self.undo_stack, self.messages)
        self.viewer = HeadViewer(self)
        self.setCentralWidget(self.viewer.widget)
        self.view = CaseView(self.session, self.viewer, self.messages)
        self.turns = TurnQueue(self)
        self.files = CaseFiles(self.session, self.undo_stack, self.messages, parent=self)
        self.landmarking = Landmarking(self.session, self.editor, self.messages, parent=self)
        self.landmark_panel = LandmarkPanel(self.session, self.landmarking, self.view)
        self.refinement_panel = RefinementPanel(self.session, self.editor, view=self.view, messages=self.messages)
        self.norms_panel = NormsPanel(self.session, self.editor, messages=self.messages, turns=self.turns)
        self.aging_panel = AgingPanel(self.session, self.editor, view=self.view, messages=self.messages)
        self.simulation_panel = SimulationPanel(self.session, self.view, messages=self.messages, turns=self.turns)
        self.surgery_panel = SurgeryPanel(self.session, self.editor, view=self.view, messages=self.messages)
        self.docks: dict[str, QDockWidget] = {}
        self.toggle_actions: dict[str, QAction] = {}
        self._build_docks()
        self._build_menus()
        self.session.events.connect(self._on_case_event)
        self.undo_stack.cleanChanged.connect(lambda _: self._update_title())
        self.session.open(Case())

    @property
    def case(self) -> Case:
        """The open case (the session's)."""
        return self.session.case

    # -- construction -----------------------------------------------------------------------------
    def _build_docks(self) -> None:
        specs = [("landmarks", "Landmarking", self.landmark_panel, Qt.LeftDockWidgetArea),
                 ("refinement", "Refinement", self.refinement_panel, Qt.LeftDockWidgetArea),
                 ("norms", "Anthropometry", self.norms_panel, Qt.RightDockWidgetArea),
                 ("aging", "Age prediction", self.aging_panel, Qt.RightDockWidgetArea),
                 ("simulation", "Simulation", self.simulation_panel, Qt.RightDockWidgetArea),
                 ("surgery", "Surgery", self.surgery_panel, Qt.RightDockWidgetArea)]
        for key, title, widget, area in specs:
            dock = QDockWidget(title, self)
            dock.setObjectName(f"dock-{key}")
            dock.setWidget(widget)
            dock.setMinimumWidth(380)
            self.addDockWidget(area, dock)
            self.docks[key] = dock
        self.tabifyDockWidget(self.docks["landmarks"], self.docks["refinement"])
        self.tabifyDockWidget(self.docks["norms"], self.docks["aging"])
        self.tabifyDockWidget(self.docks["aging"], self.docks["simulation"])
        self.tabifyDockWidget(self.docks["simulation"], self.docks["surgery"])
        self.docks["landmarks"].raise_()
        self.docks["norms"].raise_()

    def _action(self, menu, text: str, slot, *, shortcut=None, checkable: bool = False,
                checked: bool = False) -> QAction:
        act = QAction(text, self)
        if shortcut:
            act.setShortcut(QKeySequence(shortcut))
        act.setCheckable(checkable)
        if checkable:
            act.setChecked(checked)
            act.toggled.connect(slot)
        else:
            act.triggered.connect(slot)
        menu.addAction(act)
        return act

    def _build_menus(self) -> None:
        bar = self.menuBar()
        file_menu = bar.addMenu("&File")
        self._action(file_menu, "New case from scan…", self.files.new_case_dialog, shortcut=QKeySequence.New)
        self._action(file_menu, "Open…", self.files.open_dialog, shortcut=QKeySequence.Open)
        recent_menu = file_menu.addMenu("Open recent")
        recent_menu.aboutToShow.connect(lambda: self.files.fill_recent(recent_menu))
        self._action(file_menu, "Open reference head",
                     lambda: self.files.confirm_discard() and self.files.open_reference())
        file_menu.addSeparator()
        self._action(file_menu, "Save", self.files.save, shortcut=QKeySequence.Save)
        self._action(file_menu, "Save as…", self.files.save_as, shortcut=QKeySequence.SaveAs)
        file_menu.addSeparator()
        self._action(file_menu, "Save screenshot…", self._screenshot_dialog)
        self._action(file_menu, "Quit", self.close, shortcut=QKeySequence.Quit)
        edit = bar.addMenu("&Edit")
        undo = self.undo_stack.createUndoAction(self, "Undo")
        undo.setShortcut(QKeySequence.Undo)
        redo = self.undo_stack.createRedoAction(self, "Redo")
        redo.setShortcut(QKeySequence.Redo)
        edit.addAction(undo)
        edit.addAction(redo)
        view = bar.addMenu("&View")
        for part, on in SHOWN_AT_START:
            self.viewer.visible[part] = on
            self.toggle_actions[part] = self._action(
                view, f"Show {part.replace('_', ' ')}", lambda v, p=part: self.view.set_part_visible(p, v),
                checkable=True, checked=on)
        view.addSeparator()
        self._action(view, "Translucent skin", lambda v: self.viewer.set_skin_opacity(0.35 if v else 1.0),
                     checkable=True)
        self._action(view, "Orthographic projection", self.viewer.set_orthographic, checkable=True)
        self._action(view, "Skin shader (off: plain shading)", self.view.set_skin_shader, checkable=True,
                     checked=self.view.skin_shader)
        view.addSeparator()
        for key, label, sc in STANDARD_VIEWS:
            self._action(view, label, lambda _=False, k=key: self.viewer.view(k), shortcut=f"Ctrl+{sc}")
        panels = bar.addMenu("&Panels")
        for dock in self.docks.values():
            panels.addAction(dock.toggleViewAction())
        help_menu = bar.addMenu("&Help")
        self._action(help_menu, "About Head Shop", lambda: QMessageBox.about(
            self, "About Head Shop", f"{SOFTWARE_NAME} {__version__}\nAnatomical head models from scans, aged with "
            "anthropometric norms and animated with muscles.\nMethod: Kähler, Haber, Yamauchi, Seidel (2002)."))

    # -- the title --------------------------------------------------------------------------------
    def _on_case_event(self, event: Event) -> None:
        if event.kind in ("loaded", "dirty", "path"):
            self._update_title()

    def _update_title(self) -> None:
        self.setWindowTitle(f"{self.session.case.title} — {SOFTWARE_NAME} {__version__}")

    # -- closing ----------------------------------------------------------------------------------
    def closeEvent(self, event) -> None:
        unattended = self.messages.unattended
        if not (unattended or self.files.confirm_discard()):
            event.ignore()
            return
        for panel in (self.refinement_panel, self.aging_panel, self.simulation_panel, self.surgery_panel):
            panel.shutdown()
        self.landmarking.shutdown()
        self.files.close(keep_autosave=unattended)
        with warnings.catch_warnings():   # nothing connected is fine: the window is going away
            warnings.simplefilter("ignore", RuntimeWarning)
            try:
                self.undo_stack.cleanChanged.disconnect()
            except (RuntimeError, TypeError):
                pass
        self.viewer.close()
        if self._thread_limit is not None:
            self._thread_limit.restore_original_limits()
            self._thread_limit = None
        event.accept()

    def discard_changes_and_close(self) -> None:
        """Close without asking (automation: --exit)."""
        self.messages.unattended = True
        self.close()
        QApplication.instance().quit()

    # -- panels and pictures ----------------------------------------------------------------------
    def raise_panel(self, key: str) -> None:
        dock = self.docks.get(key)
        if dock is None:
            raise HeadShopError(f"unknown panel {key!r}; panels are {', '.join(self.docks)}")
        dock.show()
        dock.raise_()

    def save_screenshot(self, path: Path) -> Path:
        from workbench.core.io.atomic import atomic_path

        self.viewer.render_now()
        QApplication.processEvents()
        image = self.grab()
        with atomic_path(path, suffix=".png") as tmp:
            if not image.save(str(tmp), "PNG"):
                raise HeadShopError(f"cannot write the screenshot {path}")
        return path

    def _screenshot_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save screenshot", "headshop.png", "PNG (*.png)")
        if path:
            try:
                self.save_screenshot(Path(path))
            except Exception as exc:
                self.messages.show_error("The screenshot was not saved", exc)
