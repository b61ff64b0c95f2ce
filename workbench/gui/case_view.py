"""The 3D view of the open case: the scan, the head (in the scan's frame and units over a scan) and the landmarks."""
from __future__ import annotations

import numpy as np

from workbench.core.model.frames import in_scan_frame
from workbench.core.model.head import HeadModel
from workbench.document.events import Event
from workbench.document.session import Session
from workbench.gui.messages import StatusMessages
from workbench.gui.viewer import STATE_COLOURS, HeadViewer


class CaseView:
    """Draws the open case in ``viewer`` as it changes (it follows the session's events); the panels draw their
    previews on the same viewer and ask this for the frame the head is shown in."""

    def __init__(self, session: Session, viewer: HeadViewer, messages: StatusMessages):
        self.session = session
        self.viewer = viewer
        self.messages = messages
        self.skin_shader = True            # View ▸ Skin shader; off: plain shading
        session.events.connect(self._on_event)

    def _on_event(self, event: Event) -> None:
        if event.kind == "loaded":
            self.viewer.clear()
            if self.session.case.scan_mesh is not None:
                self.viewer.enable_picking()
            self.refresh()
        elif event.kind == "landmarks":
            self.refresh_landmarks()
        elif event.kind == "head":
            self.refresh(in_background=True)

    # -- the frame ---------------------------------------------------------------------------------
    @property
    def over_scan(self) -> bool:
        """The case has a scan: heads are shown in its frame and units."""
        return self.session.case.scan_mesh is not None

    def in_view_frame(self, head: HeadModel) -> HeadModel:
        return in_scan_frame(head) if self.over_scan else head

    def view_matrix(self, head: HeadModel) -> np.ndarray | None:
        """The 4x4 matrix from ``head``'s standard frame to the frame the view shows it in, or None (the same)."""
        return np.asarray(head.standard_to_scan, dtype=float) if self.over_scan else None

    @property
    def shading(self) -> str:
        return "skin" if self.skin_shader else "plain"

    # -- drawing -----------------------------------------------------------------------------------
    def refresh(self, in_background: bool = False) -> None:
        """Draw the case: scan, head, landmarks. ``in_background`` (a new head in the same case: a fit accepted,
        an aged head applied, undo): the head's scene is built off the GUI thread and replaces the old one
        once ready, so the window never stalls; opening a case draws it at once."""
        case = self.session.case
        head = case.head
        if case.scan_mesh is not None:
            self.viewer.set_mesh("scan", case.scan_mesh, opacity=0.85 if head is not None else 1.0)
        if head is not None:
            try:
                self.viewer.show_head(self.in_view_frame(head), shading=self.shading,
                                      done=self._head_drawn if in_background else None)
            except Exception as exc:  # a head that cannot be drawn is reported, the case is kept
                self.messages.show_error("The head cannot be drawn", exc)
        else:
            self.viewer.remove_head()
        self.refresh_landmarks()

    def _head_drawn(self, error) -> None:
        if error is not None:
            self.messages.show_error("The head cannot be drawn", error)

    def refresh_landmarks(self) -> None:
        case = self.session.case
        if case.scan_mesh is None:
            return
        names = list(case.landmarks)
        self.viewer.set_points("landmarks:scan",
                               np.array([case.landmarks[n].position for n in names]).reshape(-1, 3),
                               [STATE_COLOURS.get(case.landmarks[n].state, "#ffffff") for n in names],
                               radius=_marker_radius(case.scan_mesh), labels=names)

    # -- the View menu -----------------------------------------------------------------------------
    def set_part_visible(self, part: str, on: bool) -> None:
        self.viewer.set_visible(part, on)
        if part == "landmarks":
            self.viewer.set_visible("landmarks:scan", on)
        if part == "feature_mesh" and self.viewer.scene is not None:
            self.viewer.scene.set_visible("feature_target", on)

    def set_skin_shader(self, on: bool) -> None:
        self.skin_shader = on
        if self.viewer.scene is not None:
            try:
                self.viewer.scene.set_shading(self.shading)
            except Exception as exc:  # a driver without the shader keeps plain shading
                self.messages.show_error("The skin shader is not available", exc)
            self.viewer.request_render()


def _marker_radius(mesh) -> float:
    return float(max(mesh.extent()) * 0.008) if len(mesh.vertices) else 1.0
