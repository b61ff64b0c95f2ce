"""Age prediction panel: sex, current and target age, puffiness, uncertainty; preview, compare, apply, export."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSlider,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from workbench.core.model.dentition import counts as teeth_counts
from workbench.core.model.parts import PARTS
from workbench.document import operations
from workbench.document.commands import SetParameter
from workbench.document.events import Event
from workbench.document.session import Session
from workbench.gui.case_view import CaseView
from workbench.gui.compare_view import ComparedHead, CompareView
from workbench.gui.messages import StatusMessages
from workbench.gui.undo import CaseEditor
from workbench.gui.widgets import ProgressBar
from workbench.gui.workers import ProcessWorkerHandle
from workbench.report.age_series import write_age_series


class AgingPanel(QWidget):
    """Ages the open case's head in a job process, previews the result on the view, applies or exports it."""

    def __init__(self, session: Session, editor: CaseEditor, *, view: CaseView, messages: StatusMessages,
                 parent: QWidget | None = None):
        super().__init__(parent)
        self.session = session
        self.editor = editor
        self.view = view
        self.messages = messages
        self.handle: ProcessWorkerHandle | None = None
        self.previews: dict[float, object] = {}   # target age -> Outcome (computed, not yet applied)
        self.compare_view: CompareView | None = None
        self._projection_before: bool | None = None   # the view's projection while a comparison is orthographic
        layout = QVBoxLayout(self)
        form = QFormLayout()
        self.sex = QComboBox()
        self.sex.addItem("female", "f")
        self.sex.addItem("male", "m")
        self.sex.activated.connect(self._sex_edited)
        form.addRow("Sex", self.sex)
        self.current_age = QDoubleSpinBox(minimum=0.5, maximum=90.0, value=25.0, decimals=1, suffix=" years")
        self.current_age.editingFinished.connect(self._age_edited)
        form.addRow("Current age", self.current_age)
        self.target = QSlider(Qt.Horizontal)
        self.target.setRange(1, 25)
        self.target.setValue(5)
        self.target.setTickPosition(QSlider.TicksBelow)
        self.target.valueChanged.connect(self._target_moved)
        self.target_label = QLabel()
        row = QHBoxLayout()
        row.addWidget(self.target, 1)
        row.addWidget(self.target_label)
        form.addRow("Target age", row)
        self.puffiness = QDoubleSpinBox(minimum=0.0, maximum=0.10, singleStep=0.01, value=0.05, decimals=2)
        self.puffiness.setToolTip("Extra arc length for young children (paper §8), up to 10 %")
        form.addRow("Puffiness", self.puffiness)
        self.samples = QSpinBox(minimum=0, maximum=200, value=0)
        self.samples.setToolTip("Plausible targets sampled for the uncertainty map (0: none)")
        form.addRow("Uncertainty samples", self.samples)
        self.series_step = QSpinBox(minimum=1, maximum=10, value=4, suffix=" years")
        form.addRow("Series step", self.series_step)
        layout.addLayout(form)
        buttons = QHBoxLayout()
        self.compute_button = QPushButton("Compute")
        self.compute_button.clicked.connect(lambda: self.compute([float(self.target.value())]))
        self.series_button = QPushButton("Compute series")
        self.series_button.setToolTip("Every age from 1 to 25 in the series step: the slider then previews live")
        self.series_button.clicked.connect(self.compute_series)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.cancel_button.clicked.connect(lambda: self.handle and self.handle.cancel())
        for b in (self.compute_button, self.series_button, self.cancel_button):
            buttons.addWidget(b)
        layout.addLayout(buttons)
        self.progress = ProgressBar()
        layout.addWidget(self.progress)
        display = QFormLayout()
        self.mode = QComboBox()
        for text, key in (("After only", "after"), ("Side by side", "side"), ("Overlay (before translucent)",
                                                                                "overlay")):
            self.mode.addItem(text, key)
        self.mode.currentIndexChanged.connect(lambda _: self.show_preview())
        display.addRow("Compare", self.mode)
        self.uncertainty = QCheckBox("Colour by uncertainty (spread of positions, mm)")
        self.uncertainty.toggled.connect(lambda _: self.show_preview())
        display.addRow(self.uncertainty)
        layout.addLayout(display)
        self.message = QLabel()
        self.message.setWordWrap(True)
        layout.addWidget(self.message)
        self.scale_label = QLabel()       # SCALE ESTIMATED and z-scores beyond ±4 of the computed ages
        self.scale_label.setWordWrap(True)
        self.scale_label.setStyleSheet("color: #b00000")
        self.scale_label.hide()
        layout.addWidget(self.scale_label)
        actions = QHBoxLayout()
        self.apply_button = QPushButton("Apply to case")
        self.apply_button.clicked.connect(self.apply)
        self.export_button = QPushButton("Export age series…")
        self.export_button.clicked.connect(self.export_series)
        actions.addWidget(self.apply_button)
        actions.addWidget(self.export_button)
        layout.addLayout(actions)
        self.compare_button = QPushButton("Compare at true scale…")
        self.compare_button.setToolTip("The original and every computed age side by side: one camera, one scale "
                                       "(mm), each labelled with its age")
        self.compare_button.clicked.connect(self.show_compare)
        layout.addWidget(self.compare_button)
        layout.addStretch(1)
        self._target_moved(self.target.value())
        session.events.connect(self._on_event)

    def _on_event(self, event: Event) -> None:
        if event.kind == "loaded":
            self.case_changed()
        elif event.kind == "parameters":
            self.parameters_changed()
        elif event.kind == "head":
            self.previews.clear()

    # -- parameters -------------------------------------------------------------------------------
    def case_changed(self) -> None:
        case = self.session.case
        self.previews.clear()
        self.show_size_warnings()
        self.sex.setCurrentIndex(0 if case.sex == "f" else 1)
        age = case.age if case.age is not None else (case.head.age if case.head is not None else 25.0)
        self.current_age.setValue(float(age))
        self.message.setText("Set the subject's sex and current age, choose a target age and compute.")

    def parameters_changed(self) -> None:
        case = self.session.case
        self.sex.setCurrentIndex(0 if case.sex == "f" else 1)
        if case.age is not None:
            self.current_age.setValue(float(case.age))

    def _sex_edited(self) -> None:
        if self.sex.currentData() != self.session.case.sex:
            self.editor.push(SetParameter("sex", self.sex.currentData()))
            self.previews.clear()

    def _age_edited(self) -> None:
        if self.session.case.age is None or abs(self.current_age.value() - self.session.case.age) > 1e-9:
            self.editor.push(SetParameter("age", float(self.current_age.value())))
            self.previews.clear()

    def _target_moved(self, value: int) -> None:
        self.target_label.setText(f"{value} years")
        if float(value) in self.previews:
            self.show_preview()

    def _sync_settings(self) -> None:
        case = self.session.case
        for key, value in (("aging.puffiness", float(self.puffiness.value())),
                           ("aging.samples", int(self.samples.value()))):
            section, field = key.split(".")
            if getattr(getattr(case, section), field) != value:
                self.editor.push(SetParameter(key, value))

    # -- computing --------------------------------------------------------------------------------
    def compute_series(self) -> None:
        step = self.series_step.value()
        ages = sorted(set(list(range(1, 26, step)) + [25]))
        self.compute([float(a) for a in ages])

    def compute(self, ages: list[float]) -> None:
        if self.handle is not None and self.handle.is_running():
            return
        if self.session.case.head is None:
            self.messages.show_error("Nothing to age", Exception("open a head or fit a scan first."))
            return
        self._age_edited()
        self._sync_settings()
        self.compute_button.setEnabled(False)
        self.series_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self.handle = ProcessWorkerHandle(operations.run_ages, self, case=self.session.case, ages=ages)
        w = self.handle.worker
        w.progress.connect(lambda f, m: (self.progress.setValue(int(100 * f)), self.message.setText(m)))
        w.finished.connect(self._finished)
        w.failed.connect(self._failed)
        w.cancelled.connect(lambda: (self._idle(), self.message.setText("Cancelled; the case is unchanged.")))
        self.handle.start()

    def _idle(self) -> None:
        self.compute_button.setEnabled(True)
        self.series_button.setEnabled(True)
        self.cancel_button.setEnabled(False)

    def _failed(self, text: str) -> None:
        self._idle()
        self.message.setText("Aging failed; the case is unchanged.")
        self.messages.show_error("Aging failed", Exception(text))

    def _finished(self, outcomes: dict) -> None:
        self._idle()
        self.progress.setValue(100)
        self.previews.update(outcomes)
        self.show_size_warnings()
        ages = ", ".join(f"{a:g}" for a in sorted(outcomes))
        self.message.setText(f"Computed ages {ages}. Move the slider to preview; apply to keep one in the case.")
        if float(self.target.value()) not in self.previews and outcomes:
            self.target.setValue(int(sorted(outcomes)[0]))
        self.show_preview()

    def size_warnings(self) -> list[str]:
        """The computed ages' SCALE ESTIMATED line (once) and their z-scores beyond ±4 (issue 15 item 4)."""
        lines: list[str] = []
        for _age, outcome in sorted(self.previews.items()):
            for line in (outcome.metrics or {}).get("warnings", []):
                if (line.startswith("SCALE ESTIMATED") or "beyond ±" in line) and line not in lines:
                    lines.append(line)
        return lines

    def show_size_warnings(self) -> None:
        lines = self.size_warnings()
        self.scale_label.setText("\n".join(lines))
        self.scale_label.setVisible(bool(lines))

    def shutdown(self) -> None:
        if self.handle is not None and self.handle.is_running():
            self.handle.cancel()
            self.handle.wait(20000)
        if self.compare_view is not None:
            self.compare_view.close()

    # -- showing ----------------------------------------------------------------------------------
    def current_preview(self):
        return self.previews.get(float(self.target.value()))

    def show_preview(self) -> None:
        outcome = self.current_preview()
        if outcome is None:
            return
        v = self.view.viewer
        before, after = self.session.case.head, outcome.head
        if v.scene is None:
            return
        mode = self.mode.currentData()
        spread = after.skin_fields.get("age_spread_mm")
        scalars = np.asarray(spread, float) if (self.uncertainty.isChecked() and spread is not None) else None
        shown = self.view.in_view_frame(after)
        for part in PARTS:
            v.scene.set_part_vertices(part, shown.part(part).vertices)
        if scalars is not None:
            v.scene.set_scalars(scalars, title="uncertainty (mm)", cmap="magma",
                                clim=(0.0, max(float(np.nanmax(scalars)), 0.1)))
        else:
            v.scene.clear_scalars()
        base = self.view.in_view_frame(before)
        self._true_scale(mode in ("side", "overlay"))
        if mode in ("side", "overlay"):
            shift = np.zeros(3)
            if mode == "side":   # before on the screen's right (the subject's left), both framed together
                shift[0] = 1.15 * float(np.ptp(base.skin.vertices[:, 0]))
            v.set_mesh("before", base.skin.with_vertices(base.skin.vertices + shift),
                       opacity=0.3 if mode == "overlay" else 1.0,
                       style={"color": "#b0c4de", "smooth_shading": True})
            v.frame_points(np.vstack([shown.skin.vertices, base.skin.vertices + shift]))
            v.view("front")
        else:
            v.remove("before")
        dentition = teeth_counts((outcome.metrics or {}).get("dentition") or {})
        self.message.setText(f"Preview: {self.session.case.age or before.age:g} → {self.target.value()} years"
                             + (f", spread up to {np.nanmax(scalars):.1f} mm" if scalars is not None else "")
                             + (f"; teeth: {dentition}" if dentition else ""))
        v.request_render()

    def compared_heads(self) -> list[ComparedHead]:
        """The case's head and every computed age, youngest first, labelled with their ages."""
        case = self.session.case
        if case.head is None:
            return []
        age = case.age if case.age is not None else case.head.age
        original = [ComparedHead(case.head, f"original, {age:g} y" if age is not None else "original")]
        return original + [ComparedHead(o.head, f"{a:g} y") for a, o in sorted(self.previews.items())]

    def show_compare(self) -> CompareView | None:
        """Open (or refresh) the compare view with the original and the computed ages at one scale."""
        if not self.previews:
            self.messages.show_error("Nothing to compare", Exception("compute a target age or a series first."))
            return None
        if self.compare_view is None:
            self.compare_view = CompareView(self)
        self.compare_view.set_heads(self.compared_heads())
        self.compare_view.show()
        self.compare_view.raise_()
        return self.compare_view

    def _true_scale(self, on: bool) -> None:
        """Before and after side by side (or overlaid) are compared at one scale: the view goes orthographic, with
        its mm scale bar, and back to the projection it had when the comparison ends."""
        v = self.view.viewer
        if on and self._projection_before is None:
            self._projection_before = v.orthographic
            v.set_orthographic(True)
        elif not on and self._projection_before is not None:
            v.set_orthographic(self._projection_before)
            self._projection_before = None

    def restore_view(self) -> None:
        """Show the case's own head again (after previews)."""
        self._true_scale(False)
        self.view.viewer.remove("before")
        self.view.viewer.reset_bounds()
        self.view.refresh()

    def apply(self) -> None:
        outcome = self.current_preview()
        if outcome is None:
            self.messages.show_error("Nothing to apply", Exception("compute the target age first."))
            return
        self._true_scale(False)
        self.view.viewer.remove("before")
        self.view.viewer.reset_bounds()
        self.editor.apply_outcome(outcome, make_current=True)
        self.message.setText(f"Aged head ({self.target.value()} years) is now the case's current head.")

    def export_series(self) -> None:
        if not self.previews:
            self.messages.show_error("No age series", Exception("compute a series first."))
            return
        path, _ = QFileDialog.getSaveFileName(self, "Export age series", "age-series.glb",
                                              "glTF binary (*.glb);;Video (*.mp4 *.gif)")
        if path:
            self.export_to(Path(path))

    def export_to(self, path: Path) -> Path:
        try:
            return write_age_series({a: o.head for a, o in self.previews.items()}, path)
        except Exception as exc:
            self.messages.show_error("The age series was not exported", exc)
            raise

