"""Simulation panel: a slider per muscle and for the jaw, expression buttons, keyframed play/pause.

The mass-spring simulation runs in its own QThread; it sends skin frames to the view, which only moves points.
"""
from __future__ import annotations

import threading
import time

import numpy as np
from PySide6.QtCore import QObject, Qt, QThread, QTimer, Signal, Slot
from PySide6.QtWidgets import (QGridLayout, QGroupBox, QHBoxLayout, QLabel, QPushButton, QScrollArea, QSlider,
                               QVBoxLayout, QWidget)

FRAME_S = 1.0 / 30.0


class SimulationLoop(QObject):
    """Steps the simulator in real time in a worker thread; controls arrive from the GUI thread under a lock."""

    frame = Signal(object, float)     # skin vertices (V, 3), simulated time (s)
    failed = Signal(str)

    def __init__(self, simulator):
        super().__init__()
        self.simulator = simulator
        self._lock = threading.Lock()
        self._pending = None
        self._running = True
        self.sim_time = 0.0

    def set_controls(self, contraction: dict, jaw: float) -> None:
        with self._lock:
            self._pending = (dict(contraction), float(jaw))

    def stop(self) -> None:
        self._running = False

    @Slot()
    def run(self) -> None:
        from .. import adapters

        try:
            while self._running:
                start = time.perf_counter()
                with self._lock:
                    pending, self._pending = self._pending, None
                if pending is not None:
                    adapters.set_simulation_controls(self.simulator, *pending)
                self.sim_time += adapters.advance_simulation(self.simulator, FRAME_S)
                self.frame.emit(adapters.simulation_skin(self.simulator).copy(), self.sim_time)
                rest = FRAME_S - (time.perf_counter() - start)
                if rest > 0:
                    time.sleep(rest)
        except Exception as exc:  # a failing simulation is reported, never fatal
            self.failed.emit(str(exc) or type(exc).__name__)


class SimulationPanel(QWidget):
    def __init__(self, window, parent=None):
        super().__init__(parent)
        self.window = window
        self.thread = None
        self.loop = None
        self.sliders: dict[str, QSlider] = {}
        self.frames = 0
        self.last_frame_time = 0.0
        layout = QVBoxLayout(self)
        top = QHBoxLayout()
        self.run_button = QPushButton("Start simulation")
        self.run_button.setCheckable(True)
        self.run_button.toggled.connect(self._toggle_running)
        self.play_button = QPushButton("Play keyframes")
        self.play_button.setCheckable(True)
        self.play_button.toggled.connect(self._toggle_play)
        self.reset_button = QPushButton("Neutral")
        self.reset_button.clicked.connect(lambda: self.apply_contractions({}, 0.0))
        for b in (self.run_button, self.play_button, self.reset_button):
            top.addWidget(b)
        layout.addLayout(top)
        self.message = QLabel("Start the simulation, then move the sliders or pick an expression.")
        self.message.setWordWrap(True)
        layout.addWidget(self.message)
        self.expressions_box = QGroupBox("Expressions")
        self.expressions_grid = QGridLayout(self.expressions_box)
        layout.addWidget(self.expressions_box)
        jaw_row = QHBoxLayout()
        jaw_row.addWidget(QLabel("Jaw opening"))
        self.jaw = QSlider(Qt.Horizontal)
        self.jaw.setRange(0, 30)
        self.jaw.valueChanged.connect(lambda _: self._controls_changed())
        self.jaw_label = QLabel("0°")
        jaw_row.addWidget(self.jaw, 1)
        jaw_row.addWidget(self.jaw_label)
        layout.addLayout(jaw_row)
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        self.muscle_widget = QWidget()
        self.muscle_grid = QGridLayout(self.muscle_widget)
        scroll.setWidget(self.muscle_widget)
        layout.addWidget(scroll, 1)
        self._keyframe_timer = QTimer(self, interval=int(FRAME_S * 1000), timeout=self._keyframe_tick)
        self._keyframes = None
        self._keyframe_t = 0.0
        self._fill_expressions()

    # -- building the controls --------------------------------------------------------------------
    def _fill_expressions(self) -> None:
        from .. import adapters

        for i, name in enumerate(adapters.expression_names()):
            b = QPushButton(name.replace("_", " "))
            b.clicked.connect(lambda _=False, n=name: self.apply_expression(n))
            self.expressions_grid.addWidget(b, i // 4, i % 4)

    def _fill_muscles(self, names: list[str]) -> None:
        for s in self.sliders.values():
            s.setParent(None)
        while self.muscle_grid.count():
            item = self.muscle_grid.takeAt(0)
            if item.widget():
                item.widget().setParent(None)
        self.sliders.clear()
        for row, name in enumerate(names):
            self.muscle_grid.addWidget(QLabel(name.replace("_", " ")), row, 0)
            s = QSlider(Qt.Horizontal)
            s.setRange(0, 100)
            s.valueChanged.connect(lambda _: self._controls_changed())
            self.muscle_grid.addWidget(s, row, 1)
            self.sliders[name] = s

    def case_changed(self) -> None:
        self.stop()
        head = self.window.case.head
        self._fill_muscles([m.name for m in head.muscles] if head is not None else [])

    def head_changed(self) -> None:
        self.case_changed()

    # -- running ----------------------------------------------------------------------------------
    def _toggle_running(self, on: bool) -> None:
        if on:
            self.start()
        else:
            self.stop()

    def start(self) -> bool:
        from .. import adapters

        if self.thread is not None:
            return True
        head = self.window.case.head
        if head is None:
            self.run_button.setChecked(False)
            return False
        try:
            simulator = adapters.make_simulator(head)
        except Exception as exc:
            self.run_button.setChecked(False)
            self.window.show_error("The simulation cannot start", exc)
            return False
        self.loop = SimulationLoop(simulator)
        self.thread = QThread(self)
        self.loop.moveToThread(self.thread)
        self.thread.started.connect(self.loop.run)
        self.loop.frame.connect(self._on_frame)
        self.loop.failed.connect(self._on_failed)
        self.thread.start()
        self.run_button.setText("Stop simulation")
        self.frames = 0
        self._controls_changed()
        return True

    def stop(self) -> None:
        self.play_button.setChecked(False)
        if self.thread is not None:
            self.loop.stop()
            self.thread.quit()
            self.thread.wait(5000)
            self.thread = None
            self.loop = None
        if self.run_button.isChecked():
            self.run_button.setChecked(False)
        self.run_button.setText("Start simulation")

    def shutdown(self) -> None:
        self.stop()

    def _on_frame(self, skin: np.ndarray, sim_time: float) -> None:
        self.frames += 1
        self.last_frame_time = sim_time
        scene = self.window.viewer.scene
        if scene is not None:
            scene.set_skin_vertices(_to_view(self.window, skin))
            scene.set_contractions(self.contractions())
            self.window.viewer.plotter.render()
        if self.frames % 15 == 0:
            self.message.setText(f"Simulated {sim_time:.1f} s ({self.frames} frames)")

    def _on_failed(self, text: str) -> None:
        self.stop()
        self.window.show_error("The simulation stopped", Exception(text))

    # -- controls ---------------------------------------------------------------------------------
    def contractions(self) -> dict:
        return {n: s.value() / 100.0 for n, s in self.sliders.items() if s.value()}

    def _controls_changed(self) -> None:
        self.jaw_label.setText(f"{self.jaw.value()}°")
        if self.loop is not None:
            self.loop.set_controls(self.contractions(), float(self.jaw.value()))

    def apply_contractions(self, contraction: dict, jaw: float) -> None:
        for name, s in self.sliders.items():
            s.blockSignals(True)
            s.setValue(int(round(100 * float(contraction.get(name, 0.0)))))
            s.blockSignals(False)
        self.jaw.blockSignals(True)
        self.jaw.setValue(int(round(jaw)))
        self.jaw.blockSignals(False)
        self._controls_changed()

    def apply_expression(self, name: str) -> None:
        from .. import adapters

        try:
            contraction, jaw = adapters.expression_controls(name, self.window.case.head)
        except Exception as exc:
            self.window.show_error(f"Expression {name} cannot be used", exc)
            return
        self.apply_contractions(contraction, jaw)
        if self.loop is None:
            self.run_button.setChecked(True)
        self.message.setText(f"Expression: {name}")

    def _toggle_play(self, on: bool) -> None:
        from .. import adapters

        if not on:
            self._keyframe_timer.stop()
            return
        if self.loop is None and not self.start():
            self.play_button.setChecked(False)
            return
        self._keyframes = adapters.demo_keyframes(self.window.case.head)
        self._keyframe_t = 0.0
        self._keyframe_timer.start()

    def _keyframe_tick(self) -> None:
        from .. import adapters

        self._keyframe_t += FRAME_S
        contraction, jaw, length = adapters.keyframes_at(self._keyframes, self._keyframe_t)
        if self._keyframe_t > length:
            self._keyframe_t = 0.0
        self.apply_contractions(contraction, jaw)


def _to_view(window, skin: np.ndarray) -> np.ndarray:
    """Skin vertices in the frame the view shows the head in (the scan's frame when a scan is open)."""
    if window.scan_mesh is None:
        return skin
    m = np.asarray(window.case.head.standard_to_scan, dtype=float)
    return skin @ m[:3, :3].T + m[:3, 3]
