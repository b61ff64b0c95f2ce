"""Landmarking jobs of the window: place on the scan, predict the others in a job process, automatic initialisation.

Whether a finished prediction still belongs to the case is the document's rule (document/landmarking.py); this
only runs the jobs and applies what the rule keeps.
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject

from workbench.core.errors import HeadShopError
from workbench.document import operations
from workbench.document.case import Case
from workbench.document.commands import DeleteLandmark, LockLandmark
from workbench.document.events import Event
from workbench.document.landmarking import (
    MIN_PLACED,
    PredictionJob,
    accept_predicted,
    automatic_landmarks,
    placement,
    prediction_basis,
    prediction_fate,
    predictions_to_set,
)
from workbench.document.session import Session
from workbench.gui.messages import StatusMessages
from workbench.gui.undo import CaseEditor
from workbench.gui.workers import ProcessWorkerHandle

NO_SCAN = HeadShopError("open a scan first (File ▸ New case from scan).")


class Landmarking(QObject):
    """The landmark edits and jobs on the open case's scan; at most one prediction and one initialisation run."""

    def __init__(self, session: Session, editor: CaseEditor, messages: StatusMessages, *, parent: QObject):
        super().__init__(parent)
        self.session = session
        self.editor = editor
        self.messages = messages
        self.asked_again = False                 # a prediction was asked for while one ran
        self._newest: PredictionJob | None = None   # the latest prediction started, until its outcome is handled
        self._predict_handle: ProcessWorkerHandle | None = None
        self._auto_handle: ProcessWorkerHandle | None = None
        session.events.connect(self._on_event)

    def _on_event(self, event: Event) -> None:
        if event.kind == "loaded":
            self.asked_again = False             # a prediction asked for in the old case is not for this one

    # -- edits -------------------------------------------------------------------------------------
    def place_landmark(self, name: str, point, *, predict: bool) -> bool:
        """Place (or move) ``name`` at the scan surface point nearest to ``point``; with ``predict``, from three
        placed landmarks the others are predicted."""
        from workbench.core.geometry.mesh import closest_points

        case = self.session.case
        if case.scan_mesh is None:
            return False
        _, _, pos = closest_points(case.scan_mesh, np.asarray(point, dtype=float)[None])
        ok = self.editor.push(placement(case, name, pos[0]))
        if ok and predict and sum(lm.status == "placed" for lm in case.landmarks.values()) >= MIN_PLACED:
            self.predict_landmarks()
        return ok

    def toggle_lock(self, name: str) -> None:
        lm = self.session.case.landmarks.get(name)
        if lm is not None:
            self.editor.push(LockLandmark(name, not lm.locked))

    def remove_landmark(self, name: str) -> None:
        if name in self.session.case.landmarks:
            self.editor.push(DeleteLandmark(name))

    def accept_predicted(self) -> None:
        command = accept_predicted(self.session.case)
        if command is not None:
            self.editor.push(command)

    # -- prediction --------------------------------------------------------------------------------
    def predicting(self) -> bool:
        return self._predict_handle is not None and self._predict_handle.is_running()

    @property
    def pending(self) -> bool:
        """A prediction was started and its outcome is not handled yet."""
        return self._newest is not None

    def predict_landmarks(self) -> None:
        """Predict the unplaced landmarks from the placed ones (§6.1) in a job process: with four or more placed
        the joint landmark fit takes about a second, which the window must not wait for."""
        case = self.session.case
        placed = prediction_basis(case)
        if case.scan_mesh is None:
            self.messages.show_error("No scan", NO_SCAN)
            return
        if len(placed) < MIN_PLACED:
            self.messages.show_error("The landmarks cannot be predicted", HeadShopError(
                f"{len(placed)} landmark(s) placed; place at least {MIN_PLACED} to predict the others."))
            return
        if self.predicting():
            self.asked_again = True
            return
        self.asked_again = False
        self.messages.status(f"Predicting the landmarks from {len(placed)} placed…")
        job = PredictionJob(case, placed)
        handle = ProcessWorkerHandle(operations.predict_case_landmarks, self, case=case, scan=case.scan_mesh,
                                     placed=placed)
        handle.worker.finished.connect(lambda predicted, j=job: self._predicted(j, predicted))
        handle.worker.failed.connect(lambda text, j=job: self._predict_failed(j, text))
        self._newest = job
        self._predict_handle = handle.start()

    def _fate(self, job: PredictionJob, *, failed: bool):
        fate = prediction_fate(job, newest=self._newest, case=self.session.case, asked_again=self.asked_again,
                               failed=failed)
        if job is self._newest:              # handled: a rerun below may start at once, while its thread ends
            self._newest = None
            self._predict_handle = None
        return fate

    def _predict_failed(self, job: PredictionJob, text: str) -> None:
        fate = self._fate(job, failed=True)
        if fate.apply:
            self.messages.show_error("The landmarks cannot be predicted", HeadShopError(text))
        if fate.rerun:                        # asked again meanwhile: the new placed set may predict
            self.predict_landmarks()

    def _predicted(self, job: PredictionJob, predicted: dict) -> None:
        fate = self._fate(job, failed=False)
        if fate.rerun:
            self.predict_landmarks()
        if not fate.apply:
            return
        command = predictions_to_set(predicted, job)
        if command is not None:
            self.editor.push(command)
            self.messages.status(f"Predicted {len(command.landmarks)} landmarks from {len(job.placed)} placed")

    # -- automatic initialisation ------------------------------------------------------------------
    def auto_initialise(self) -> None:
        """Propose every landmark with no clicks: the fit's automatic pose search, in a worker process."""
        case = self.session.case
        if case.scan_mesh is None:
            self.messages.show_error("No scan", NO_SCAN)
            return
        if self._auto_handle is not None and self._auto_handle.is_running():
            return
        self.messages.status("Automatic initialisation: finding the face…")
        self._auto_handle = ProcessWorkerHandle(operations.auto_landmarks, self, case=case)
        w = self._auto_handle.worker
        w.progress.connect(lambda f, m: self.messages.show_progress(f, f"Automatic initialisation: {m}"))
        w.finished.connect(lambda proposed, c=case: self._auto_finished(c, proposed))
        w.failed.connect(lambda text: (self.messages.show_progress(None),
                                       self.messages.show_error("Automatic initialisation failed",
                                                                HeadShopError(text))))
        self._auto_handle.start()

    def _auto_finished(self, case: Case, proposed: dict) -> None:
        self.messages.show_progress(None)
        if case is not self.session.case:     # another case was opened meanwhile: these are not its landmarks
            return
        command, least = automatic_landmarks(case, proposed)
        self.editor.push(command)
        self.messages.status(f"Automatic initialisation proposed {len(command.landmarks)} landmarks; least "
                             "confident: " + ", ".join(f"{n} ({c:.2f})" for c, n in least)
                             + ". Check and correct them.")

    def shutdown(self) -> None:
        """The window closes: a job's thread must not outlive it."""
        for handle in (self._predict_handle, self._auto_handle):
            if handle is not None and handle.is_running():
                handle.cancel()
                handle.wait(20000)
