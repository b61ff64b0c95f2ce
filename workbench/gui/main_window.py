"""The main window: the case as a document, the 3D view in the middle, dockable panels around it."""
from __future__ import annotations

import os
import threading
import warnings
from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QAction, QKeySequence, QUndoStack
from PySide6.QtWidgets import QApplication, QDockWidget, QFileDialog, QLabel, QMainWindow, QMessageBox

from workbench import SOFTWARE_NAME, __version__
from workbench.core.errors import HeadShopError
from workbench.core.model.frames import in_scan_frame
from workbench.document import autosave as autosave_mod
from workbench.document import operations
from workbench.document import recent as recent_mod
from workbench.document.case import Case, PlacedLandmark
from workbench.document.casefile import is_case_file, open_case
from workbench.document.commands import (
    ApplyOutcome,
    DeleteLandmark,
    LockLandmark,
    MoveLandmark,
    PlaceLandmark,
    SetLandmarks,
)
from workbench.document.saving import save_case
from workbench.gui.undo import CaseUndoCommand
from workbench.gui.viewer import STATE_COLOURS, TURN_MS, HeadViewer
from workbench.gui.widgets import ProgressBar

MESH_FILTER = "Scans and meshes (*.obj *.ply *.stl *.off *.glb *.gltf *.vtk *.vtp);;All files (*)"
CASE_FILTER = "Head Shop cases and heads (*.hcase *.head);;All files (*)"
AUTOSAVE_MS = 60_000


class MainWindow(QMainWindow):
    def __init__(self):
        super().__init__()
        from workbench.gui.workers import one_numeric_thread, prepare_job_processes

        self._thread_limit = one_numeric_thread()
        prepare_job_processes()
        # the norm tables are parsed off the GUI thread now, not on the first head change (~0.2 s)
        threading.Thread(target=operations.warm_norms, name="warm-norms", daemon=True).start()
        self.case = Case()
        self.scan_mesh = None             # the scan as a Mesh (scan frame)
        self.undo_stack = QUndoStack(self)
        self.viewer = HeadViewer(self)
        self.setCentralWidget(self.viewer.widget)
        self.viewer.picked.connect(self._on_pick)
        self.status_label = QLabel()
        self.progress = ProgressBar()
        self.progress.setMaximumWidth(260)
        self.progress.setValue(0)   # always shown: a bar appearing would resize, and re-render, the 3D view
        self.statusBar().addWidget(self.status_label, 1)
        self.statusBar().addPermanentWidget(self.progress)
        self._build_panels()
        self._build_menus()
        self._attach_case(self.case)
        self._autosave_timer = QTimer(self, interval=AUTOSAVE_MS, timeout=self._autosave)
        self._autosave_timer.start()
        self.undo_stack.cleanChanged.connect(lambda _: self._update_title())

    # -- construction -----------------------------------------------------------------------------
    def _build_panels(self) -> None:
        from workbench.gui.panels.aging import AgingPanel
        from workbench.gui.panels.landmarks import LandmarkPanel
        from workbench.gui.panels.norms import NormsPanel
        from workbench.gui.panels.refinement import RefinementPanel
        from workbench.gui.panels.simulation import SimulationPanel

        self.landmark_panel = LandmarkPanel(self)
        self.refinement_panel = RefinementPanel(self)
        self.norms_panel = NormsPanel(self)
        self.aging_panel = AgingPanel(self)
        self.simulation_panel = SimulationPanel(self)
        self.docks = {}
        specs = [("landmarks", "Landmarking", self.landmark_panel, Qt.LeftDockWidgetArea),
                 ("refinement", "Refinement", self.refinement_panel, Qt.LeftDockWidgetArea),
                 ("norms", "Anthropometry", self.norms_panel, Qt.RightDockWidgetArea),
                 ("aging", "Age prediction", self.aging_panel, Qt.RightDockWidgetArea),
                 ("simulation", "Simulation", self.simulation_panel, Qt.RightDockWidgetArea)]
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
        self.docks["landmarks"].raise_()
        self.docks["norms"].raise_()

    def _action(self, menu, text, slot, shortcut=None, checkable=False, checked=False):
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
        self._action(file_menu, "New case from scan…", self.new_case_dialog, QKeySequence.New)
        self._action(file_menu, "Open…", self.open_dialog, QKeySequence.Open)
        self.recent_menu = file_menu.addMenu("Open recent")
        self.recent_menu.aboutToShow.connect(self._fill_recent)
        self._action(file_menu, "Open reference head", self.open_reference)
        file_menu.addSeparator()
        self._action(file_menu, "Save", self.save, QKeySequence.Save)
        self._action(file_menu, "Save as…", self.save_as, QKeySequence.SaveAs)
        file_menu.addSeparator()
        self._action(file_menu, "Save screenshot…", self._screenshot_dialog)
        self._action(file_menu, "Quit", self.close, QKeySequence.Quit)
        edit = bar.addMenu("&Edit")
        undo = self.undo_stack.createUndoAction(self, "Undo")
        undo.setShortcut(QKeySequence.Undo)
        redo = self.undo_stack.createRedoAction(self, "Redo")
        redo.setShortcut(QKeySequence.Redo)
        edit.addAction(undo)
        edit.addAction(redo)
        view = bar.addMenu("&View")
        self.toggle_actions = {}
        for part, on in (("scan", True), ("skin", True), ("skull", False), ("mandible", False),
                         ("muscles", False), ("eyes", True), ("teeth", True), ("tongue", True),
                         ("landmarks", True), ("skull_landmarks", False), ("labels", False),
                         ("feature_mesh", False)):
            self.viewer.visible[part] = on
            self.toggle_actions[part] = self._action(
                view, f"Show {part.replace('_', ' ')}", lambda v, p=part: self.set_part_visible(p, v),
                checkable=True, checked=on)
        view.addSeparator()
        self._action(view, "Translucent skin", lambda v: self.viewer.set_skin_opacity(0.35 if v else 1.0),
                     checkable=True)
        self._action(view, "Orthographic projection", self.viewer.set_orthographic, checkable=True)
        self.shader_action = self._action(view, "Skin shader (off: plain shading)", self._set_skin_shader,
                                          checkable=True, checked=True)
        view.addSeparator()
        for key, label, sc in (("front", "Frontal", "1"), ("profile_right", "Profile (right side)", "2"),
                               ("profile_left", "Profile (left side)", "3"),
                               ("three_quarter", "Three-quarter", "4"), ("top", "Vertex (from above)", "5")):
            self._action(view, label, lambda _=False, k=key: self.viewer.view(k), f"Ctrl+{sc}")
        panels = bar.addMenu("&Panels")
        for dock in self.docks.values():
            panels.addAction(dock.toggleViewAction())
        help_menu = bar.addMenu("&Help")
        self._action(help_menu, "About Head Shop", lambda: QMessageBox.about(
            self, "About Head Shop", f"{SOFTWARE_NAME} {__version__}\nAnatomical head models from scans, aged with "
            "anthropometric norms and animated with muscles.\nMethod: Kähler, Haber, Yamauchi, Seidel (2002)."))

    # -- the case ---------------------------------------------------------------------------------
    def _attach_case(self, case: Case) -> None:
        if self.case is not None:
            self.case.events.disconnect(self._on_case_event)
        self.case = case
        case.events.connect(self._on_case_event)
        self._predict_again = False                   # a prediction asked for in the old case is not for this one
        self.undo_stack.clear()
        self.viewer.clear()
        self.scan_mesh = None
        if case.scan is not None:
            self._load_scan_mesh()
        self.refresh_view()
        for panel in (self.landmark_panel, self.refinement_panel, self.norms_panel, self.aging_panel,
                      self.simulation_panel):
            if hasattr(panel, "case_changed"):
                panel.case_changed()
        self._update_title()

    def _on_case_event(self, event) -> None:
        if event.kind == "landmarks":
            self.refresh_landmarks()
        elif event.kind == "head":
            # one piece of work per event-loop turn, so the window answers between them
            steps = [lambda: self.refresh_view(in_background=True)]
            steps += [panel.head_changed for panel in (self.norms_panel, self.aging_panel, self.simulation_panel)
                      if hasattr(panel, "head_changed")]
            self._in_turns(steps)
        elif event.kind in ("dirty", "path"):
            self._update_title()
        elif event.kind == "parameters":
            for panel in (self.norms_panel, self.aging_panel):
                if hasattr(panel, "parameters_changed"):
                    panel.parameters_changed()

    def _in_turns(self, steps: list) -> None:
        """Run ``steps`` one per event-loop turn, in order (the first at once)."""
        if steps:
            steps[0]()
            if steps[1:]:
                QTimer.singleShot(TURN_MS, self, lambda: self._in_turns(steps[1:]))

    def push(self, command) -> bool:
        """Apply a document command through the undo stack; a refused edit is shown, not raised."""
        wrapper = CaseUndoCommand(self, command)
        self.undo_stack.push(wrapper)
        if wrapper.failed is not None:
            self.show_error("That edit was refused", wrapper.failed)
            return False
        return True

    def _update_title(self) -> None:
        self.setWindowTitle(f"{self.case.title} — {SOFTWARE_NAME} {__version__}")

    # -- opening and saving -----------------------------------------------------------------------
    @property
    def interactive(self) -> bool:
        """False under automation (HEADSHOP_NONINTERACTIVE=1, --exit): no modal questions, nothing waits."""
        return not (getattr(self, "_force_close", False) or os.environ.get("HEADSHOP_NONINTERACTIVE") == "1")

    def confirm_discard(self) -> bool:
        if not self.case.dirty or not self.interactive:
            return True
        answer = QMessageBox.question(self, "Unsaved changes", f"Save the changes to {self.case.title.rstrip(' *')}?",
                                      QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel, QMessageBox.Save)
        if answer == QMessageBox.Save:
            return self.save()
        return answer == QMessageBox.Discard

    def open_reference(self, sex: str = "f") -> None:
        from workbench.core.reference.heads import load_reference

        try:
            head = load_reference(sex)
        except HeadShopError as exc:
            self.show_error("The reference head cannot be opened", exc)
            return
        case = Case.from_head(head, source=f"reference:{sex}")
        case.dirty = False
        self._attach_case(case)
        self.status(f"Reference head ({'female' if sex == 'f' else 'male'}, {head.age:g} years)")

    def open_path(self, path) -> bool:
        """Open a case, a head file or a scan; on failure the current case stays as it is."""
        path = Path(path)
        try:
            if not path.is_file():
                raise HeadShopError(f"{path}: no such file.")
            if is_case_file(path):
                recovery = autosave_mod.find_recovery(path)
                if recovery is not None and self.interactive and QMessageBox.question(
                        self, "Recover unsaved work?", f"An autosave newer than {path.name} exists. Recover it?"
                ) == QMessageBox.Yes:
                    case = autosave_mod.recover(path)
                else:
                    case = open_case(path)
            else:
                case = self._case_from_scan(path)
        except Exception as exc:
            self.show_error(f"Cannot open {path.name}", exc)
            return False
        self._attach_case(case)
        if case.path is not None:
            recent_mod.add_recent(case.path)
        report = self.case.scan.unit_report if self.case.scan is not None else {}
        self.status(f"Opened {path.name}" + (f" — unit {report.get('unit')} assumed ({report.get('confidence')}); "
                                             f"{report.get('warning') or ''}" if report else ""))
        return True

    def _case_from_scan(self, path: Path, units: str = "auto") -> Case:
        from workbench.core.io.meshio import read_mesh

        mesh, report = read_mesh(path, units=units)
        case = Case.from_scan(path, {"requested": units, "unit": report.unit, "scale_to_mm": report.scale_to_mm,
                                     "confidence": report.confidence, "reason": report.reason,
                                     "warning": report.warning or ""})
        case.dirty = True
        self._pending_scan = mesh
        if report.warning:
            self.status(f"Units: {report.warning}")
        return case

    def _load_scan_mesh(self) -> None:
        mesh = getattr(self, "_pending_scan", None)
        self._pending_scan = None
        if mesh is None:
            from workbench.document.operations import read_scan

            try:
                mesh = read_scan(self.case.scan.path, units=str(self.case.scan.unit_report.get("requested", "auto")))
            except Exception as exc:
                self.show_error("The case's scan cannot be read", exc)
                return
        self.scan_mesh = mesh
        self.viewer.enable_picking()

    def new_case_dialog(self) -> None:
        self._open_dialog("New case from scan", MESH_FILTER)

    def open_dialog(self) -> None:
        self._open_dialog("Open case or head", CASE_FILTER)

    def _open_dialog(self, title: str, filters: str) -> None:
        if self.confirm_discard():
            path, _ = QFileDialog.getOpenFileName(self, title, "", filters)
            if path:
                self.open_path(path)

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        for p in recent_mod.recent_files():
            self.recent_menu.addAction(str(p), lambda p=p: self.confirm_discard() and self.open_path(p))
        if not self.recent_menu.actions():
            self.recent_menu.addAction("(none)").setEnabled(False)

    def save(self) -> bool:
        if self.case.path is None:
            return self.save_as()
        return self.save_to(self.case.path)

    def save_as(self) -> bool:
        path, _ = QFileDialog.getSaveFileName(self, "Save case", "case.hcase", CASE_FILTER)
        return bool(path) and self.save_to(Path(path))

    def save_to(self, path) -> bool:
        try:
            save_case(self.case, Path(path))
        except Exception as exc:
            self.show_error("The case was not saved", exc)
            return False
        autosave_mod.discard_autosave(self.case.path)
        recent_mod.add_recent(self.case.path)
        self.undo_stack.setClean()
        self.status(f"Saved {Path(path).name}")
        self._update_title()
        return True

    def _autosave(self) -> None:
        try:
            autosave_mod.autosave(self.case)
        except Exception as exc:  # autosave must never interrupt work; say so in the status bar
            self.status(f"Autosave failed: {exc}")

    def closeEvent(self, event) -> None:
        if getattr(self, "_force_close", False) or self.confirm_discard():
            for panel in (self.refinement_panel, self.aging_panel, self.simulation_panel):
                if hasattr(panel, "shutdown"):
                    panel.shutdown()
            for handle in (getattr(self, "_predict_handle", None), getattr(self, "_auto_handle", None)):
                if handle is not None and handle.is_running():   # a QThread must not outlive its window
                    handle.cancel()
                    handle.wait(20000)
            self._autosave_timer.stop()
            with warnings.catch_warnings():   # nothing connected is fine: the window is going away
                warnings.simplefilter("ignore", RuntimeWarning)
                try:
                    self.undo_stack.cleanChanged.disconnect()
                except (RuntimeError, TypeError):
                    pass
            if not getattr(self, "_force_close", False):
                autosave_mod.discard_autosave(self.case.path)
            self.viewer.close()
            if self._thread_limit is not None:
                self._thread_limit.restore_original_limits()
                self._thread_limit = None
            event.accept()
        else:
            event.ignore()

    def discard_changes_and_close(self) -> None:
        """Close without asking (automation: --exit)."""
        self._force_close = True
        self.close()
        QApplication.instance().quit()

    # -- the 3D view ------------------------------------------------------------------------------
    def refresh_view(self, in_background: bool = False) -> None:
        """Draw the case: scan, head, landmarks. ``in_background`` (a new head in the same case: a fit accepted,
        an aged head applied, undo): the head's scene is built off the GUI thread and replaces the old one
        once ready, so the window never stalls; opening a case draws it at once."""
        head = self.case.head
        if self.scan_mesh is not None:
            self.viewer.set_mesh("scan", self.scan_mesh, opacity=0.85 if head is not None else 1.0)
        if head is not None:
            # Over a scan the head is shown in the scan's frame and units.
            shown = in_scan_frame(head) if self.scan_mesh is not None else head
            shading = "skin" if self.shader_action.isChecked() else "plain"
            try:
                self.viewer.show_head(shown, shading=shading, done=self._head_drawn if in_background else None)
            except Exception as exc:  # a head that cannot be drawn is reported, the case is kept
                self.show_error("The head cannot be drawn", exc)
        else:
            self.viewer.remove_head()
        self.refresh_landmarks()

    def _head_drawn(self, error) -> None:
        if error is not None:
            self.show_error("The head cannot be drawn", error)

    def refresh_landmarks(self) -> None:
        states = {n: (lm.position, lm.state) for n, lm in self.case.landmarks.items()}
        if self.scan_mesh is not None:
            names = list(states)
            self.viewer.set_points("landmarks:scan", np.array([states[n][0] for n in names]).reshape(-1, 3),
                                   [STATE_COLOURS.get(states[n][1], "#ffffff") for n in names],
                                   radius=_marker_radius(self.scan_mesh), labels=names)
        self.landmark_panel.refresh(states)

    def set_part_visible(self, part: str, on: bool) -> None:
        self.viewer.set_visible(part, on)
        if part == "landmarks":
            self.viewer.set_visible("landmarks:scan", on)
        if part == "feature_mesh" and self.viewer.scene is not None:
            self.viewer.scene.set_visible("feature_target", on)

    def _set_skin_shader(self, on: bool) -> None:
        if self.viewer.scene is not None:
            try:
                self.viewer.scene.set_shading("skin" if on else "plain")
            except Exception as exc:  # a driver without the shader keeps plain shading
                self.show_error("The skin shader is not available", exc)
            self.viewer.request_render()

    # -- landmarking ------------------------------------------------------------------------------
    def _on_pick(self, point) -> None:
        if self.scan_mesh is None or not self.landmark_panel.place_mode.isChecked():
            return
        name = self.landmark_panel.current_name()
        if name:
            self.place_landmark(name, point)

    def place_landmark(self, name: str, point) -> bool:
        """Place (or move) ``name`` at the scan surface point nearest to ``point``."""
        from workbench.core.geometry.mesh import closest_points

        if self.scan_mesh is None:
            return False
        _, _, pos = closest_points(self.scan_mesh, np.asarray(point, dtype=float)[None])
        existing = self.case.landmarks.get(name)
        cmd = MoveLandmark(name, pos[0]) if existing is not None else PlaceLandmark(name, pos[0])
        ok = self.push(cmd)
        if ok:
            self.landmark_panel.next_unplaced({n: (lm.position, lm.state) for n, lm in self.case.landmarks.items()})
            placed = [lm for lm in self.case.landmarks.values() if lm.status == "placed"]
            if len(placed) >= 3 and self.landmark_panel.auto_predict.isChecked():
                self.predict_landmarks()
        return ok

    def toggle_lock(self, name: str) -> None:
        lm = self.case.landmarks.get(name)
        if lm is not None:
            self.push(LockLandmark(name, not lm.locked))

    def remove_landmark(self, name: str) -> None:
        if name in self.case.landmarks:
            self.push(DeleteLandmark(name))

    def accept_predicted(self) -> None:
        predicted = {n: lm.position for n, lm in self.case.landmarks.items() if lm.status == "predicted"}
        if predicted:
            self.push(SetLandmarks([PlacedLandmark(n, p, "placed") for n, p in predicted.items()],
                                   source="accept predicted"))

    def predict_landmarks(self) -> None:
        """Predict the unplaced landmarks from the placed ones (§6.1) in a job process: with four or more placed
        the joint landmark fit takes about a second, which the window must not wait for. A placement made while
        a prediction runs makes that result stale: it is dropped and the prediction runs again."""
        from workbench.gui.workers import ProcessWorkerHandle

        placed = {n: lm.position for n, lm in self.case.landmarks.items() if lm.status == "placed" or lm.locked}
        if self.scan_mesh is None:
            self.show_error("No scan", HeadShopError("open a scan first (File ▸ New case from scan)."))
            return
        if len(placed) < 3:
            self.show_error("The landmarks cannot be predicted",
                            HeadShopError(f"{len(placed)} landmark(s) placed; place at least 3 to predict the others."))
            return
        if self.predicting():
            self._predict_again = True
            return
        self._predict_again = False
        self.status(f"Predicting the landmarks from {len(placed)} placed…")
        case = self.case
        handle = ProcessWorkerHandle("workbench.document.operations:predict_case_landmarks", self, case=case,
                                     scan=self.scan_mesh, placed=placed)
        handle.worker.finished.connect(lambda predicted, h=handle, p=placed: self._predicted(h, case, predicted, p))
        handle.worker.failed.connect(lambda text, h=handle: self._predict_failed(h, case, text))
        self._predict_handle = handle.start()

    def predicting(self) -> bool:
        handle = getattr(self, "_predict_handle", None)
        return handle is not None and handle.is_running()

    def _predict_done(self, handle, case) -> bool:
        """Whether a finished prediction job's outcome is for the window as it is now. A job whose thread ended
        before its signal arrived may already have been followed by a newer one (that one reports instead); a
        job for a case that has been replaced meanwhile is dropped, and a request made in the new case runs."""
        if handle is not self._predict_handle:
            return False
        self._predict_handle = None
        if case is not self.case:
            if self._predict_again:
                self.predict_landmarks()
            return False
        return True

    def _predict_failed(self, handle, case, text: str) -> None:
        if self._predict_done(handle, case):
            self.show_error("The landmarks cannot be predicted", HeadShopError(text))
            if self._predict_again:                  # asked again meanwhile: the new placed set may predict
                self.predict_landmarks()

    def _predicted(self, handle, case, predicted: dict, placed: dict) -> None:
        if not self._predict_done(handle, case):
            return
        now = {n: lm.position for n, lm in self.case.landmarks.items() if lm.status == "placed" or lm.locked}
        same = now.keys() == placed.keys() and all(np.allclose(now[n], placed[n]) for n in now)
        if self._predict_again or not same:          # placed landmarks changed meanwhile: predict from them
            if len(now) >= 3:                        # (fewer after an undo: nothing to predict from, nor asked)
                self.predict_landmarks()
            return
        new = [lm for n, lm in predicted.items() if n not in placed]
        if new:
            self.push(SetLandmarks(new, source="warp prediction"))
            self.status(f"Predicted {len(new)} landmarks from {len(placed)} placed")

    def auto_initialise(self) -> None:
        """Propose every landmark with no clicks: the fit's automatic pose search, in a worker process."""
        from workbench.gui.workers import ProcessWorkerHandle

        if self.scan_mesh is None:
            self.show_error("No scan", HeadShopError("open a scan first (File ▸ New case from scan)."))
            return
        if getattr(self, "_auto_handle", None) is not None and self._auto_handle.is_running():
            return
        self.status("Automatic initialisation: finding the face…")
        self._auto_handle = ProcessWorkerHandle("workbench.document.operations:auto_landmarks", self, case=self.case)
        w = self._auto_handle.worker
        w.progress.connect(lambda f, m: self.show_progress(f, f"Automatic initialisation: {m}"))
        w.finished.connect(self._auto_finished)
        w.failed.connect(lambda text: (self.show_progress(None),
                                       self.show_error("Automatic initialisation failed", HeadShopError(text))))
        self._auto_handle.start()

    def _auto_finished(self, proposed: dict) -> None:
        self.show_progress(None)
        keep = {n for n, lm in self.case.landmarks.items() if lm.status == "placed" or lm.locked}
        items = [PlacedLandmark(n, p, s if s in ("predicted", "mid-air") else "predicted")
                 for n, (p, s, _c) in proposed.items() if n not in keep]
        self.push(SetLandmarks(items, source="automatic initialisation"))
        low = sorted((c, n) for n, (_p, _s, c) in proposed.items() if n not in keep)[:3]
        self.status(f"Automatic initialisation proposed {len(items)} landmarks; least confident: "
                    + ", ".join(f"{n} ({c:.2f})" for c, n in low) + ". Check and correct them.")

    # -- long operations --------------------------------------------------------------------------
    def apply_outcome(self, outcome, make_current=None) -> None:
        self.push(ApplyOutcome(outcome, make_current=make_current))

    def show_progress(self, fraction: float | None, message: str = "") -> None:
        if fraction is None:
            self.progress.setValue(0)
        else:
            self.progress.setValue(int(round(100 * max(0.0, min(1.0, fraction)))))
        if message:
            self.status(message)

    # -- messages and pictures --------------------------------------------------------------------
    def status(self, text: str) -> None:
        self.status_label.setText(text)

    def show_error(self, title: str, exc) -> None:
        text = str(exc) or type(exc).__name__
        self.status(f"{title}: {text.splitlines()[0]}")
        self.last_error = (title, text)
        if not self.interactive:
            return
        box = QMessageBox(QMessageBox.Warning, title, text, QMessageBox.Ok, self)
        box.setWindowModality(Qt.WindowModal)
        self.last_error = (title, text)
        box.open()
        self._error_box = box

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
                self.show_error("The screenshot was not saved", exc)


def _marker_radius(mesh) -> float:
    return float(max(mesh.extent()) * 0.008) if len(mesh.vertices) else 1.0
