"""Landmarking panel: the catalogue with each landmark's definition and state; click on the scan to place."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtGui import QBrush, QColor, QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from workbench.core.model.landmarks import catalogue
from workbench.document.events import Event
from workbench.document.session import Session
from workbench.gui.case_view import CaseView
from workbench.gui.landmarking import Landmarking
from workbench.gui.viewer import STATE_COLOURS


class LandmarkPanel(QWidget):
    """The landmarks of the open case and the landmarking actions; a click on the scan places the selected one.
    Holds no landmark data of its own."""

    def __init__(self, session: Session, landmarking: Landmarking, view: CaseView, *, parent: QWidget | None = None):
        super().__init__(parent)
        self.session = session
        self.controller = landmarking
        self.catalogue = catalogue()
        self.names = list(self.catalogue.names_of("skin"))
        layout = QVBoxLayout(self)
        self.summary = QLabel()
        layout.addWidget(self.summary)
        self.table = QTableWidget(len(self.names), 3)
        self.table.setHorizontalHeaderLabels(["Landmark", "Name", "State"])
        self.table.verticalHeader().setVisible(False)
        self.table.setSelectionBehavior(QAbstractItemView.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.NoEditTriggers)
        self.table.horizontalHeader().setSectionResizeMode(1, QHeaderView.Stretch)
        for row, name in enumerate(self.names):
            self.table.setItem(row, 0, QTableWidgetItem(name))
            self.table.setItem(row, 1, QTableWidgetItem(self.catalogue.entry(name).full_name))
            self.table.setItem(row, 2, QTableWidgetItem("—"))
        self.table.currentCellChanged.connect(lambda *_: self._show_definition())
        layout.addWidget(self.table, 1)
        self.definition = QLabel()
        self.definition.setWordWrap(True)
        self.definition.setMinimumHeight(60)
        self.definition.setTextInteractionFlags(Qt.TextSelectableByMouse)
        layout.addWidget(self.definition)
        self.place_mode = QCheckBox("Click on the scan places the selected landmark")
        self.place_mode.setChecked(True)
        layout.addWidget(self.place_mode)
        self.auto_predict = QCheckBox("Predict the others after each placement (from 3 placed)")
        self.auto_predict.setChecked(True)
        layout.addWidget(self.auto_predict)
        row1 = QHBoxLayout()
        self.auto_button = QPushButton("Automatic initialisation")
        self.auto_button.setToolTip("Find the face and propose every landmark with a confidence")
        self.auto_button.clicked.connect(lambda: self.controller.auto_initialise())
        self.predict_button = QPushButton("Predict the others")
        self.predict_button.setToolTip("Warp the reference landmarks onto the placed ones (3 or more)")
        self.predict_button.clicked.connect(lambda: self.controller.predict_landmarks())
        row1.addWidget(self.auto_button)
        row1.addWidget(self.predict_button)
        layout.addLayout(row1)
        row2 = QHBoxLayout()
        self.lock_button = QPushButton("Lock / unlock")
        self.lock_button.clicked.connect(lambda: self._on_selected(self.controller.toggle_lock))
        self.delete_button = QPushButton("Remove")
        self.delete_button.clicked.connect(lambda: self._on_selected(self.controller.remove_landmark))
        self.accept_button = QPushButton("Accept predicted")
        self.accept_button.setToolTip("Turn every predicted landmark into a placed one")
        self.accept_button.clicked.connect(lambda: self.controller.accept_predicted())
        for b in (self.lock_button, self.delete_button, self.accept_button):
            row2.addWidget(b)
        layout.addLayout(row2)
        QShortcut(QKeySequence("Ctrl+Down"), self, activated=lambda: self.step(1))
        QShortcut(QKeySequence("Ctrl+Up"), self, activated=lambda: self.step(-1))
        QShortcut(QKeySequence("N"), self, activated=lambda: self.step(1))
        QShortcut(QKeySequence("P"), self, activated=lambda: self.step(-1))
        self.table.selectRow(0)
        self.refresh({})
        session.events.connect(self._on_event)
        view.viewer.picked.connect(self._on_pick)

    def _on_event(self, event: Event) -> None:
        if event.kind in ("landmarks", "loaded"):
            self.refresh(self._states())

    def _states(self) -> dict:
        return {n: (lm.position, lm.state) for n, lm in self.session.case.landmarks.items()}

    # -- placing -----------------------------------------------------------------------------------
    def _on_pick(self, point) -> None:
        name = self.current_name()
        if self.session.case.scan_mesh is not None and self.place_mode.isChecked() and name:
            self.place(name, point)

    def place(self, name: str, point) -> bool:
        """Place (or move) ``name`` at the scan point nearest ``point``, predicting the others when that is on;
        then select the next landmark still to place."""
        ok = self.controller.place_landmark(name, point, predict=self.auto_predict.isChecked())
        if ok:
            self.next_unplaced(self._states())
        return ok

    # -- selection --------------------------------------------------------------------------------
    def current_name(self) -> str | None:
        row = self.table.currentRow()
        return self.names[row] if 0 <= row < len(self.names) else None

    def select(self, name: str) -> None:
        if name in self.names:
            self.table.selectRow(self.names.index(name))

    def step(self, delta: int) -> None:
        row = (max(self.table.currentRow(), 0) + delta) % len(self.names)
        self.table.selectRow(row)

    def next_unplaced(self, states: dict) -> None:
        """After a placement, move to the next landmark that is not yet placed or locked."""
        start = max(self.table.currentRow(), 0)
        for k in range(1, len(self.names) + 1):
            name = self.names[(start + k) % len(self.names)]
            if states.get(name, (None, ""))[1] not in ("placed", "locked"):
                self.select(name)
                return

    def _on_selected(self, fn) -> None:
        name = self.current_name()
        if name:
            fn(name)

    def _show_definition(self) -> None:
        name = self.current_name()
        if name:
            e = self.catalogue.entry(name)
            self.definition.setText(f"<b>{name}</b> — {e.full_name} ({e.side}).<br>{e.definition}")

    # -- state ------------------------------------------------------------------------------------
    def refresh(self, states: dict) -> None:
        """``states``: name -> (position, status) for the landmarks on the scan."""
        counts: dict[str, int] = {}
        for row, name in enumerate(self.names):
            status = states.get(name, (None, "—"))[1]
            counts[status] = counts.get(status, 0) + 1
            item = self.table.item(row, 2)
            item.setText(status)
            colour = STATE_COLOURS.get(status)
            item.setForeground(QBrush(QColor(colour)) if colour else QBrush())
        shown = ", ".join(f"{counts[k]} {k}" for k in ("placed", "locked", "predicted", "mid-air") if counts.get(k))
        self.summary.setText(f"Scan landmarks: {shown or 'none yet'} of {len(self.names)}")
        self._show_definition()
