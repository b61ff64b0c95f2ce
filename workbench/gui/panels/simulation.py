"""Simulation panel: a slider per muscle and for the jaw, expression buttons, keyframed play/pause.

The mass-spring simulation runs in its own QThread; it sends skin frames to the view, which only moves points.
"""
from __future__ import annotations

import queue
import time

import numpy as np
from PySide6.QtCore import Qt, QThread, QTimer, Signal
from PySide6.QtWidgets import (
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QScrollArea,
    QSlider,
    QVBoxLayout,
    QWidget,
)

from workbench.document import operations
from workbench.document.events import Event
from workbench.document.session import Session
from workbench.gui.case_view import CaseView
from workbench.gui.messages import StatusMessages
from workbench.gui.turns import TurnQueue

FRAME_S = 1.0 / 30.0
SLOW_FRAME_S = 0.05   # a frame slower than this (software rendering) switches animation to plain shading


class SimulationLoop(QThread):
    """Drives the mass-spring simulation, which runs in real time in a child process (numerical kernels hold
    Python's GIL; in this process they would stall the window). This thread relays frames to the GUI thread."""

    ready = Signal(int)               # number of muscles, once the mass-spring system is built
    frame = Signal(object, object, float)   # skin vertices (V, 3) in the view's frame, their normals, time (s)
    failed = Signal(str)

    def __init__(self, head, parent=None, view=None):
        super().__init__(parent)
        self.head = head
        self.view = view                  # 4x4 standard-to-view matrix (the scan's frame), or None
        from workbench.gui.workers import job_context

        ctx = job_context()
        self._ctx = ctx
        self._controls = ctx.Queue()
        self._frames = ctx.Queue()
        self._drawn = ctx.Event()
        self._drawn.set()
        self._stop = ctx.Event()

    def set_controls(self, contraction: dict, jaw: float) -> None:
        self._controls.put((dict(contraction), float(jaw)))

    def frame_drawn(self) -> None:
        self._drawn.set()

    def stop(self) -> None:
        self._stop.set()

    def run(self) -> None:
        from workbench.gui.jobs import run_simulation
        from workbench.gui.workers import start_child

        child = self._ctx.Process(target=run_simulation, daemon=True,
                                  args=(self.head, FRAME_S, self._controls, self._frames, self._drawn, self._stop,
                                        self.view))
        start_child(child)
        try:
            while not self._stop.is_set():
                try:
                    msg = self._frames.get(timeout=0.2)
                except queue.Empty:
                    if not child.is_alive():
                        self.failed.emit(f"the simulation process stopped (exit code {child.exitcode}).")
                        return
                    continue
                if msg[0] == "frame":
                    self.frame.emit(msg[1], msg[2], msg[3])
                elif msg[0] == "ready":
                    self.ready.emit(msg[1])
                else:
                    self.failed.emit(msg[1])
                    return
        finally:
            self._stop.set()
            child.join(timeout=5)
            if child.is_alive():
                child.terminate()


class SimulationPanel(QWidget):
    """Animates the open case's head in real time: muscle and jaw sliders, expressions, keyframes."""

    def __init__(self, session: Session, view: CaseView, *, messages: StatusMessages, turns: TurnQueue,
                 parent: QWidget | None = None):
        super().__init__(parent)
        self.session = session
        self.view = view
        self.messages = messages
        self.turns = turns
        self.thread: SimulationLoop | None = None
        self.loop: SimulationLoop | None = None
        self.sliders: dict[str, QSlider] = {}
        self.frames = 0
        self.last_frame_time = 0.0
        self._frame_seconds: list[float] = []
        self._downgraded = False
        self._hid_landmarks = False      # the panel hid the landmark spheres for the simulation
        self._note = ""                  # what the panel changed in the view for the simulation, said in it
        self._pending_frame = None       # newest (skin, time) not yet drawn
        self._awaiting_render = False    # a frame was applied; the simulation waits until it is rendered
        self._update_s = 0.0
        view.viewer.rendered.connect(self._on_rendered)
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
        # Texts that change while animating sit in fixed-size labels: a label whose size hint changes makes Qt
        # lay out and repaint the whole window, which would land in the frame's event-loop pass.
        self.counter = _fixed_label("Simulated 9999.9 s (99999 frames)")
        layout.addWidget(self.counter)
        self.expressions_box = QGroupBox("Expressions")
        self.expressions_grid = QGridLayout(self.expressions_box)
        layout.addWidget(self.expressions_box)
        jaw_row = QHBoxLayout()
        jaw_row.addWidget(QLabel("Jaw opening"))
        self.jaw = QSlider(Qt.Horizontal)
        self.jaw.setRange(0, 30)
        self.jaw.valueChanged.connect(lambda _: self._controls_changed())
        self.jaw_label = _fixed_label("30°")
        self.jaw_label.setText("0°")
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
        session.events.connect(self._on_event)

    def _on_event(self, event: Event) -> None:
        if event.kind == "loaded":
            self.case_changed()
        elif event.kind == "head":       # after the view has taken the new head, in a later turn
            self.turns.later(self.case_changed)

    # -- building the controls --------------------------------------------------------------------
    def _fill_expressions(self) -> None:
        for i, name in enumerate(operations.expression_names()):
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
        head = self.session.case.head
        self._fill_muscles([m.name for m in head.muscles] if head is not None else [])

    # -- running ----------------------------------------------------------------------------------
    def _toggle_running(self, on: bool) -> None:
        if on:
            self.start()
        else:
            self.stop()

    def start(self) -> bool:
        if self.thread is not None:
            return True
        head = self.session.case.head
        if head is None:
            self.run_button.setChecked(False)
            return False
        if not head.muscles:
            self.run_button.setChecked(False)
            self.messages.show_error("The simulation cannot start", Exception(
                "this head has no muscles; use a head derived from the reference head."))
            return False
        from workbench.gui.workers import quiet_garbage_collector

        quiet_garbage_collector()
        self.loop = SimulationLoop(head, self, view=self.view.view_matrix(head))
        self.thread = self.loop
        self.loop.frame.connect(self._on_frame)
        self.loop.failed.connect(self._on_failed)
        self.loop.ready.connect(lambda n: self.message.setText(f"Simulating {n} muscles in real time" + self._note))
        self.thread.start()
        self.message.setText("Building the mass-spring system…")
        self.run_button.setText("Stop simulation")
        self.frames = 0
        self._lighten_scene()
        self._controls_changed()
        return True

    def stop(self) -> None:
        self.play_button.setChecked(False)
        if self.thread is not None:
            self.loop.stop()
            self.thread.wait(10000)
            self.thread = None
            self.loop = None
        self._pending_frame = None
        self._awaiting_render = False
        if self.run_button.isChecked():
            self.run_button.setChecked(False)
        self.run_button.setText("Start simulation")
        self._restore_quality()

    def shutdown(self) -> None:
        self.stop()

    def _on_frame(self, skin: np.ndarray, normals: np.ndarray, sim_time: float) -> None:
        """Keep only the newest frame; it is drawn at the viewer's next render (renders never pile up)."""
        if self.loop is None:
            return
        self._pending_frame = (skin, normals, sim_time)
        self.view.viewer.request_render(before=self._draw_pending)

    def _draw_pending(self) -> None:
        if self._pending_frame is None or self.loop is None:
            return
        skin, normals, sim_time = self._pending_frame
        self._pending_frame = None
        self.frames += 1
        self.last_frame_time = sim_time
        scene = self.view.viewer.scene
        if scene is not None:
            start = time.perf_counter()
            scene.set_skin_vertices(skin, normals)      # computed by the child: copies only
            scene.set_contractions(self.contractions())
            self._update_s = time.perf_counter() - start
            self._awaiting_render = True
        else:
            self.loop.frame_drawn()
        if self.frames % 15 == 0:
            self.counter.setText(f"Simulated {sim_time:.1f} s ({self.frames} frames)")

    def _on_rendered(self, seconds: float) -> None:
        """The frame is on screen: ask the simulation for the next one."""
        if not self._awaiting_render:
            return
        self._awaiting_render = False
        scene = self.view.viewer.scene
        if scene is not None:
            self._adapt_quality(scene, self._update_s + seconds)
        if self.loop is not None:
            self.loop.frame_drawn()

    def _adapt_quality(self, scene, seconds: float) -> None:
        """On a slow (software) renderer, animate with plain shading so a frame never stalls the window."""
        self._frame_seconds.append(seconds)
        if (not self._downgraded and len(self._frame_seconds) >= 5 and scene.shading == "skin"
                and float(np.median(self._frame_seconds[-5:])) > SLOW_FRAME_S):
            scene.set_shading("plain")
            self._downgraded = True
            self.message.setText(f"Frames take {1000 * np.median(self._frame_seconds[-5:]):.0f} ms with the skin "
                                 "shader on this renderer: plain shading while animating.")

    def _lighten_scene(self) -> None:
        """Before the first frame: landmark spheres hidden (they cost a quarter of a software-rendered frame) and,
        on a software renderer or a view that already renders slowly, plain shading from the first frame."""
        viewer = self.view.viewer
        scene = viewer.scene
        if scene is None:
            return
        notes = []
        if scene.is_visible("landmarks"):
            scene.set_visible("landmarks", False)
            self._hid_landmarks = True
            notes.append("landmarks hidden while simulating (shown again when it stops)")
        if scene.shading == "skin" and (software_renderer(viewer.plotter) or viewer.last_render_s > SLOW_FRAME_S):
            scene.set_shading("plain")
            self._downgraded = True
            notes.append("plain shading while animating on this software renderer")
        self._note = "".join(f"; {n}" for n in notes)
        if notes:
            self.message.setText(f"Building the mass-spring system…{self._note}")
        viewer.request_render()

    def _restore_quality(self) -> None:
        viewer = self.view.viewer
        scene = viewer.scene
        if scene is not None and (self._downgraded or self._hid_landmarks):
            if self._downgraded and self.view.skin_shader:
                scene.set_shading("skin")
            if self._hid_landmarks and viewer.visible.get("landmarks", True):
                scene.set_visible("landmarks", True)
            viewer.request_render()
        self._downgraded = False
        self._hid_landmarks = False
        self._frame_seconds = []

    def _on_failed(self, text: str) -> None:
        self.stop()
        self.messages.show_error("The simulation stopped", Exception(text))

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
        try:
            contraction, jaw = operations.expression_controls(name, self.session.case.head)
        except Exception as exc:
            self.messages.show_error(f"Expression {name} cannot be used", exc)
            return
        self.apply_contractions(contraction, jaw)
        if self.loop is None:
            self.run_button.setChecked(True)
        self.message.setText(f"Expression: {name}")

    def _toggle_play(self, on: bool) -> None:
        if not on:
            self._keyframe_timer.stop()
            return
        if self.loop is None and not self.start():
            self.play_button.setChecked(False)
            return
        self._keyframes = operations.demo_keyframes(self.session.case.head)
        self._keyframe_t = 0.0
        self._keyframe_timer.start()

    def _keyframe_tick(self) -> None:
        self._keyframe_t += FRAME_S
        contraction, jaw, length = operations.keyframes_at(self._keyframes, self._keyframe_t)
        if self._keyframe_t > length:
            self._keyframe_t = 0.0
        self.apply_contractions(contraction, jaw)


def _fixed_label(widest: str) -> QLabel:
    """A label of fixed size, wide enough for ``widest``: new text repaints it alone, never the layout."""
    label = QLabel(widest)
    label.setFixedSize(label.sizeHint())
    label.setText("")
    return label


_SOFTWARE = {}


def software_renderer(plotter) -> bool:
    """The OpenGL implementation is a CPU one (Mesa llvmpipe/softpipe, SwiftShader): asked once per window."""
    ren_win = plotter.ren_win
    key = id(ren_win)
    if key not in _SOFTWARE:
        try:
            text = ren_win.ReportCapabilities().lower()
        except Exception:  # no GL context yet: decide from measured frames instead
            return False
        _SOFTWARE[key] = any(name in text for name in ("llvmpipe", "softpipe", "swiftshader", "software rasterizer"))
    return _SOFTWARE[key]
