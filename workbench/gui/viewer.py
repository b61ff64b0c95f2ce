"""The central 3D view: a pyvistaqt QtInteractor showing the scan, the head's parts, landmarks and overlays."""
from __future__ import annotations

import numpy as np
import pyvista as pv
from pyvistaqt import QtInteractor
from PySide6.QtCore import QObject, QTimer, Signal

from workbench.core.mesh import Mesh

# Colours by landmark state: what the analyst must tell apart at a glance.
STATE_COLOURS = {"placed": "#1f77ff", "predicted": "#ffb000", "mid-air": "#ff2d2d", "locked": "#7a00ff",
                 "reference": "#20c040", "refined": "#00c8c8"}
PART_STYLE = {
    "skin": dict(color="#e8b89a", smooth_shading=True, specular=0.25, specular_power=20),
    "skull": dict(color="#f2ead8", smooth_shading=True),
    "mandible": dict(color="#e6dcc4", smooth_shading=True),
    "eyes": dict(color="#f8f8f8", smooth_shading=True),
    "upper_teeth": dict(color="#fffbe8"),
    "lower_teeth": dict(color="#fffbe8"),
    "tongue": dict(color="#c0505a", smooth_shading=True),
    "scan": dict(color="#9fb4c8", smooth_shading=True),
}
# Layers of a HeadScene the View menu toggles, and those shown at start.
HEAD_LAYERS = ("skin", "skull", "mandible", "eyes", "teeth", "tongue", "muscles", "landmarks", "skull_landmarks",
               "labels", "feature_mesh")
DEFAULT_ON = ("skin", "eyes", "teeth", "tongue", "landmarks")


def polydata(mesh: Mesh) -> pv.PolyData:
    from workbench.render.scene import polydata as render_polydata

    return render_polydata(mesh.vertices.copy(), mesh.faces)


class HeadViewer(QObject):
    """Owns the interactor and the actors; the panels call it, it never changes the document."""

    picked = Signal(object)  # (3,) surface point under a left click, in mm

    def __init__(self, parent=None):
        super().__init__(parent)
        # multi_samples=0: depth peeling keeps translucent skin visible; no auto-update: render only on change
        self.plotter = QtInteractor(parent, multi_samples=0, auto_update=False)
        self.plotter.set_background("#30343a", top="#5a6270")
        self.widget = self.plotter.interactor if hasattr(self.plotter, "interactor") else self.plotter
        self.actors: dict[str, object] = {}
        self.meshes: dict[str, pv.PolyData] = {}
        self.visible: dict[str, bool] = {}
        self.skin_opacity = 1.0
        self._pick_enabled = False
        self._bounds = None
        self.scene = None                 # workbench.render.scene.HeadScene of the head shown
        self._render_pending = False
        self.plotter.add_axes(interactive=False)

    # -- content ----------------------------------------------------------------------------------
    def request_render(self) -> None:
        """One render after the current batch of changes (the interactor does not re-render on its own)."""
        if not self._render_pending:
            self._render_pending = True
            QTimer.singleShot(0, self._render_now)

    def _render_now(self) -> None:
        self._render_pending = False
        self.plotter.render()

    def set_mesh(self, key: str, mesh: Mesh | None, scalars=None, clim=None, legend: str | None = None,
                 cmap: str = "viridis", opacity: float = 1.0, style: dict | None = None) -> None:
        self.remove(key)
        if mesh is None or len(mesh.faces) == 0:
            return
        pd = polydata(mesh)
        kwargs = dict(PART_STYLE.get(key.split(":")[0], {"color": "#cccccc"}))
        kwargs.update(style or {})
        if scalars is not None:
            pd.point_data["values"] = np.asarray(scalars, dtype=float)
            kwargs.pop("color", None)
            kwargs.update(scalars="values", cmap=cmap, clim=clim, nan_color="#808080",
                          scalar_bar_args={"title": legend or "", "n_labels": 5, "fmt": "%.1f",
                                           "vertical": True, "position_x": 0.88, "position_y": 0.1})
            kwargs["show_scalar_bar"] = bool(legend)
        actor = self.plotter.add_mesh(pd, name=key, opacity=opacity, reset_camera=False, pickable=True, **kwargs)
        self.actors[key], self.meshes[key] = actor, pd
        actor.SetVisibility(self.visible.get(key.split(":")[0], True))
        if self._bounds is None:
            self._bounds = pd.bounds
            self.view("front")
        self.request_render()

    def set_points(self, key: str, points: np.ndarray, colours: list, radius: float = 1.6,
                   labels: list | None = None) -> None:
        self.remove(key)
        self.remove(key + ":labels")
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(pts) == 0:
            return
        cloud = pv.PolyData(pts)
        rgb = np.array([pv.Color(c).int_rgb for c in colours], dtype=np.uint8)
        cloud.point_data["rgb"] = rgb
        glyphs = cloud.glyph(geom=pv.Sphere(radius=radius, theta_resolution=12, phi_resolution=12),
                             scale=False, orient=False)
        actor = self.plotter.add_mesh(glyphs, scalars="rgb", rgb=True, name=key, reset_camera=False,
                                      pickable=False)
        self.actors[key], self.meshes[key] = actor, glyphs
        actor.SetVisibility(self.visible.get(key.split(":")[0], True))
        if labels:
            lab = self.plotter.add_point_labels(pts, labels, font_size=11, point_size=1, shape_opacity=0.35,
                                                name=key + ":labels", always_visible=True, reset_camera=False)
            self.actors[key + ":labels"] = lab
            lab.SetVisibility(self.visible.get(key.split(":")[0], True) and self.visible.get("labels", False))
        self.request_render()

    def show_head(self, head, shading: str = "plain") -> None:
        """Draw a head with the render package's HeadScene (parts, muscles, landmarks, skin shader)."""
        from workbench.render.scene import HeadScene

        self.remove_head()
        visible = [k for k in HEAD_LAYERS if self.visible.get(k, k in DEFAULT_ON)]
        self.scene = HeadScene(self.plotter, head, shading=shading, visible=visible)
        self.scene.set_skin_opacity(self.skin_opacity)
        if self._bounds is None:
            self._bounds = polydata(head.skin).bounds
            self.view("front")
        self.plotter.render()

    def remove_head(self) -> None:
        if self.scene is not None:
            for actor in self.scene.actors.values():
                self.plotter.remove_actor(actor, reset_camera=False)
            for title in list(self.plotter.scalar_bars.keys()):
                self.plotter.remove_scalar_bar(title)
            self.scene = None

    def remove(self, key: str) -> None:
        if key in self.actors:
            self.plotter.remove_actor(self.actors.pop(key), reset_camera=False)
            self.meshes.pop(key, None)
            self.request_render()

    def clear(self) -> None:
        for key in list(self.actors):
            self.remove(key)
        self.remove_head()
        self._bounds = None

    # -- toggles and views ------------------------------------------------------------------------
    def set_visible(self, group: str, on: bool) -> None:
        self.visible[group] = on
        if self.scene is not None and group in HEAD_LAYERS:
            self.scene.set_visible(group, on)
        for key, actor in self.actors.items():
            base = key.split(":")[0]
            if base == group or (group == "labels" and key.endswith(":labels")):
                if key.endswith(":labels"):
                    on_now = self.visible.get(base, True) and self.visible.get("labels", False)
                else:
                    on_now = on
                actor.SetVisibility(on_now)
        self.plotter.render()

    def set_skin_opacity(self, opacity: float) -> None:
        self.skin_opacity = opacity
        if self.scene is not None:
            self.scene.set_skin_opacity(opacity)
        self.plotter.render()

    def set_orthographic(self, on: bool) -> None:
        if on:
            self.plotter.enable_parallel_projection()
        else:
            self.plotter.disable_parallel_projection()
        self.plotter.render()

    def view(self, name: str) -> None:
        """Standard anthropometric views of a head in the standard frame (x left, y up, z forward)."""
        bounds = self._bounds or (-100, 100, -120, 120, -100, 100)
        centre = np.array([(bounds[0] + bounds[1]) / 2, (bounds[2] + bounds[3]) / 2, (bounds[4] + bounds[5]) / 2])
        size = max(bounds[1] - bounds[0], bounds[3] - bounds[2], bounds[5] - bounds[4])
        directions = {"front": (0, 0, 1), "profile_right": (-1, 0, 0), "profile_left": (1, 0, 0),
                      "three_quarter": (0.6, 0, 0.8), "top": (0, 1, 0.001)}
        d = np.array(directions.get(name, (0, 0, 1)), dtype=float)
        d /= np.linalg.norm(d)
        up = (0, 0, -1) if name == "top" else (0, 1, 0)
        # Far enough that the bounds fit both the height and the (often narrow) width of the view.
        w, h = max(self.widget.width(), 1), max(self.widget.height(), 1)
        distance = 1.15 * size / (2 * np.tan(np.radians(15))) / min(1.0, w / h) + 0.5 * size
        self.plotter.camera_position = [tuple(centre + d * distance), tuple(centre), up]
        self.plotter.reset_camera_clipping_range()
        self.plotter.render()

    def reset_bounds(self) -> None:
        self._bounds = None

    # -- picking ----------------------------------------------------------------------------------
    def enable_picking(self) -> None:
        if self._pick_enabled:
            return
        self._pick_enabled = True
        self.plotter.enable_surface_point_picking(callback=self._on_pick, show_point=False, show_message=False,
                                                  left_clicking=True, pickable_window=False)

    def _on_pick(self, point) -> None:
        if point is not None:
            self.picked.emit(np.asarray(point, dtype=float))

    def close(self) -> None:
        self.plotter.close()
