"""Refinement panel: run the fit in a worker thread, step through its iterations, accept or revert."""
from __future__ import annotations

import time

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSlider,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from workbench.document import operations
from workbench.document.events import Event
from workbench.document.session import Session
from workbench.gui.case_view import CaseView
from workbench.gui.messages import StatusMessages
from workbench.gui.undo import CaseEditor
from workbench.gui.widgets import ProgressBar
from workbench.gui.workers import ProcessWorkerHandle


class RefinementPanel(QWidget):
    """Runs the fit of the open case, previews its iterations on the view, and accepts or reverts it."""

    def __init__(self, session: Session, editor: CaseEditor, *, view: CaseView, messages: StatusMessages,
                 parent=None):
        super().__init__(parent)
        self.session = session
        self.editor = editor
        self.view = view
        self.messages = messages
        self.handle: ProcessWorkerHandle | None = None
        self.result = None          # (Outcome, FitResult) of the last finished fit, until accepted/reverted
        self.preview_done = False   # the chosen iteration is fully drawn (its overlays come one per frame)
        self.finished_at = 0.0      # perf_counter when the last fit's result arrived (before its preview is drawn)
        self._overlay_serial = 0    # the newest preview's overlays; older ones stop
        layout = QVBoxLayout(self)
        form = QFormLayout()
        self.iterations = QSpinBox(minimum=0, maximum=8, value=3)
        self.iterations.setToolTip("Feature-mesh refinement iterations (paper §6.2; 3 is the default)")
        form.addRow("Iterations", self.iterations)
        layout.addLayout(form)
        row = QHBoxLayout()
        self.run_button = QPushButton("Fit head to scan")
        self.run_button.clicked.connect(self.start_fit)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.cancel_button.clicked.connect(self.cancel)
        row.addWidget(self.run_button)
        row.addWidget(self.cancel_button)
        layout.addLayout(row)
        self.progress = ProgressBar()
        self.progress.setRange(0, 100)
        layout.addWidget(self.progress)
        self.message = QLabel("Place landmarks (or run automatic initialisation), then fit.")
        self.message.setWordWrap(True)
        layout.addWidget(self.message)
        self.confidence = QLabel("")       # the fit's self-check (core/fitting/confidence.py), after every fit
        self.confidence.setWordWrap(True)
        layout.addWidget(self.confidence)
        layout.addWidget(QLabel("Iteration shown:"))
        self.step = QSlider(Qt.Horizontal)
        self.step.setRange(0, 0)
        self.step.setEnabled(False)
        self.step.valueChanged.connect(self.show_iteration)
        layout.addWidget(self.step)
        self.step_label = QLabel()
        self.step_label.setWordWrap(True)
        layout.addWidget(self.step_label)
        self.show_features = QCheckBox("Show feature meshes F (reference) and F* (scan)")
        self.show_features.setChecked(True)
        self.show_features.toggled.connect(lambda _: self.show_iteration(self.step.value()))
        self.show_distance = QCheckBox("Colour the skin by scan-to-skin distance (mm)")
        self.show_distance.setChecked(True)
        self.show_distance.toggled.connect(lambda _: self.show_iteration(self.step.value()))
        layout.addWidget(self.show_features)
        layout.addWidget(self.show_distance)
        row2 = QHBoxLayout()
        self.accept_button = QPushButton("Accept fit")
        self.accept_button.clicked.connect(self.accept)
        self.revert_button = QPushButton("Revert")
        self.revert_button.clicked.connect(self.revert)
        for b in (self.accept_button, self.revert_button):
            b.setEnabled(False)
            row2.addWidget(b)
        layout.addLayout(row2)
        layout.addStretch(1)
        session.events.connect(self._on_event)

    def _on_event(self, event: Event) -> None:
        if event.kind == "loaded":
            self.case_changed()

    # -- running ----------------------------------------------------------------------------------
    def start_fit(self) -> None:
        if self.handle is not None and self.handle.is_running():
            return
        if self.session.case.scan is None:
            self.messages.show_error("No scan", Exception("open a scan first (File ▸ New case from scan)."))
            return
        self.run_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self.progress.setValue(0)
        self.message.setText("Fitting…")
        self.handle = ProcessWorkerHandle(operations.run_fit_preview, self, case=self.session.case,
                                          iterations=self.iterations.value())
        w = self.handle.worker
        w.progress.connect(self._on_progress)
        w.finished.connect(self._on_finished)
        w.failed.connect(self._on_failed)
        w.cancelled.connect(self._on_cancelled)
        self.handle.start()

    def cancel(self) -> None:
        if self.handle is not None:
            self.handle.cancel()
            self.message.setText("Cancelling…")

    def shutdown(self) -> None:
        if self.handle is not None and self.handle.is_running():
            self.handle.cancel()
            self.handle.wait(20000)

    def _done(self) -> None:
        self.run_button.setEnabled(True)
        self.cancel_button.setEnabled(False)
        self.messages.show_progress(None)

    def _on_progress(self, fraction: float, message: str) -> None:
        self.progress.setValue(int(round(100 * fraction)))
        self.message.setText(message or "Fitting…")
        self.messages.show_progress(fraction, message)

    def _on_failed(self, text: str) -> None:
        self._done()
        self.message.setText("The fit failed; the case is unchanged.")
        self.messages.show_error("The fit failed", Exception(text))

    def _on_cancelled(self) -> None:
        self._done()
        self.message.setText("Fit cancelled; the case is unchanged.")

    def _on_finished(self, result) -> None:
        self.finished_at = time.perf_counter()   # when the worker's result arrived (before the preview is drawn)
        self._done()
        self.progress.setValue(100)
        self.result = result
        outcome, fit = result
        n = len(getattr(fit, "iterations", []) or [])
        self.step.blockSignals(True)      # one preview below, not a second one from valueChanged
        self.step.setRange(0, max(n - 1, 0))
        self.step.setEnabled(n > 0)
        self.step.setValue(max(n - 1, 0))
        self.step.blockSignals(False)
        self.accept_button.setEnabled(True)
        self.revert_button.setEnabled(True)
        m = outcome.metrics
        med, p95 = m.get("distance_median_mm"), m.get("distance_p95_mm")
        stats = f"scan-to-skin median {med:.2f} mm, 95th percentile {p95:.2f} mm" if med is not None else ""
        self.message.setText(f"Fit finished in {n} iterations. {stats} Accept to use it, or revert.")
        self.confidence.setText(confidence_text(fit.confidence))
        self.show_iteration(self.step.value())

    # -- stepping through iterations ---------------------------------------------------------------
    def show_iteration(self, k: int) -> None:
        if self.result is None:
            return
        self.preview_done = False
        outcome, fit = self.result
        view = fit_iteration_view(fit, k, self.view.over_scan)
        v = self.view.viewer
        if v.scene is None or v.scene.head.skin.n_vertices != len(view["skin"]):
            # Preview the fitted head over the scan until it is accepted or reverted; its actors are built off
            # the GUI thread (a scene build is ~0.1-0.3 s of work) and the overlays follow once it is shown.
            shown = self.view.in_view_frame(fit.head)
            self.step_label.setText("Drawing the fitted head…")
            result = self.result
            v.show_head(shown, shading="plain", done=lambda error: self._preview_ready(result, error))
            return
        # One overlay per event-loop turn: the window handles input and timers between them.
        steps = [lambda: self._show_distance(view), lambda: self._show_features(view),
                 lambda: self._show_added(view)]
        self._overlay_serial += 1
        self._run_steps(steps, self._overlay_serial, self.result)

    def _run_steps(self, steps: list, serial: int, result) -> None:
        if serial != self._overlay_serial or result is not self.result:
            return                                     # superseded by a newer preview, an accept or a revert
        if not steps:
            self.preview_done = True
            return
        steps[0]()
        self.view.viewer.after_next_render(lambda: self._run_steps(steps[1:], serial, result))

    def _preview_ready(self, result, error) -> None:
        if error is not None:
            self.messages.show_error("The fitted head cannot be drawn", error)
            return
        if result is self.result:
            self.show_iteration(self.step.value())

    def _show_distance(self, view: dict) -> None:
        scene = self.view.viewer.scene
        scene.clear_scalars()             # the colour map's own copy of the skin is drawn fresh below
        scene.set_skin_vertices(view["skin"])
        if self.show_distance.isChecked():
            scene.set_scalars(view["distance"], title="distance (mm)", clim=(0.0, view["distance_max"]))
        self.step_label.setText(view["text"])

    def _show_features(self, view: dict) -> None:
        v = self.view.viewer
        for layer in ("feature_mesh", "feature_target"):
            if layer in v.scene.actors:
                v.plotter.remove_actor(v.scene.actors.pop(layer), reset_camera=False)
        if self.show_features.isChecked() and view["F"] is not None:
            v.scene.set_feature_mesh(view["F"][0], view["F*"][0], view["F"][1])

    def _show_added(self, view: dict) -> None:
        added = view["added"]
        self.view.viewer.set_points("refined", added, ["#00c8c8"] * len(added), radius=view["marker"])

    def accept(self) -> None:
        if self.result is None:
            return
        outcome, _ = self.result
        self._clear_overlays()
        self.editor.apply_outcome(outcome)
        self.result = None
        self.accept_button.setEnabled(False)
        self.revert_button.setEnabled(False)
        self.message.setText("Fit accepted: the fitted head is the case's current head (undo reverts it).")

    def revert(self) -> None:
        self.result = None
        self._clear_overlays()
        self.view.refresh()
        self.accept_button.setEnabled(False)
        self.revert_button.setEnabled(False)
        self.step.setEnabled(False)
        self.message.setText("Fit discarded; the case is unchanged.")

    def _clear_overlays(self) -> None:
        self.view.viewer.remove("refined")
        scene = self.view.viewer.scene
        if scene is not None:
            scene.clear_scalars()
            for layer in ("feature_mesh", "feature_target"):
                if layer in scene.actors:
                    self.view.viewer.plotter.remove_actor(scene.actors.pop(layer), reset_camera=False)

    def case_changed(self) -> None:
        self.result = None
        self.confidence.setText("")
        self.accept_button.setEnabled(False)
        self.revert_button.setEnabled(False)
        self.progress.setValue(0)
        has_scan = self.session.case.scan is not None
        self.run_button.setEnabled(has_scan)
        self.message.setText("Place landmarks (or run automatic initialisation), then fit." if has_scan
                             else "Open a scan (File ▸ New case from scan) to fit the reference head to it.")


def confidence_text(conf) -> str:
    """The self-check line under the fit's message: the score, the mark, the coverage and what looks wrong."""
    if conf is None:
        return ""
    if conf.passed:
        return f"Self-check: {conf.summary()}."
    return (f"Self-check: {conf.summary()}. {conf.message()} Accepting keeps this head marked "
            f"{conf.mark}.")


def fit_iteration_view(fit, k: int, scan_frame: bool) -> dict:
    """What the refinement panel draws for iteration ``k``: F and F*, the pairs added, the distance map."""
    head = fit.head
    m = np.asarray(head.standard_to_scan, float) if scan_frame else np.eye(4)
    unit = float(getattr(fit, "working_to_final", 1.0))

    def frame(p):   # the fit's working frame (reference size) → what the view shows
        p = np.asarray(p, float).reshape(-1, 3) * unit
        return p @ m[:3, :3].T + m[:3, 3]

    records = list(fit.iterations or [])
    dist = np.asarray(head.skin_fields.get("scan_distance", np.full(head.skin.n_vertices, np.nan)), float)
    finite = dist[np.isfinite(dist)]
    skin = head.skin.vertices @ m[:3, :3].T + m[:3, 3]
    out = {"skin": skin, "distance": dist, "F": None, "F*": None, "added": np.zeros((0, 3)),
           "distance_max": float(np.percentile(finite, 98)) if len(finite) else 1.0,
           "marker": 0.004 * float(np.ptp(skin, axis=0).max())}
    summary = fit.distances[min(k + 1, len(fit.distances) - 1)] if fit.distances else {}
    if not records:
        out["text"] = f"No refinement iterations; median distance {summary.get('median_mm', float('nan')):.2f} mm"
        return out
    rec = records[min(k, len(records) - 1)]
    tris = np.asarray(rec.triangles)
    out["F"] = (frame(rec.f_vertices), tris)
    out["F*"] = (frame(rec.fstar_vertices), tris)
    n_old = len(rec.fstar_vertices) - int(rec.accepted_new + rec.rejected_scan + rec.rejected_skin)
    new = np.asarray(rec.fstar_vertices)[max(n_old, 0):]
    out["added"] = frame(new[np.isfinite(new).all(axis=1)])
    out["text"] = (f"Iteration {rec.iteration} of {len(records)}: {rec.accepted_new} landmark pairs added "
                   f"({rec.rejected_scan} rejected on the scan, {rec.rejected_skin} on the skin), "
                   f"{rec.pairs_total} in all; median scan-to-skin distance "
                   f"{summary.get('median_mm', float('nan')):.2f} mm, "
                   f"95th percentile {summary.get('p95_mm', float('nan')):.2f} mm.")
    return out
