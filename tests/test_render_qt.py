"""The scene and the skin shader inside a pyvistaqt QtInteractor, as the GUI embeds them (Xvfb, GLX)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyvistaqt")

from workbench.core.reference.heads import load_reference  # noqa: E402
from workbench.render.scene import HeadScene  # noqa: E402

pytestmark = pytest.mark.gui


def test_head_scene_renders_in_a_qt_interactor_with_the_skin_shader_and_translucency(qtbot):
    from pyvistaqt import QtInteractor

    head = load_reference("f")
    plotter = QtInteractor(multi_samples=0)
    plotter.resize(320, 320)
    plotter.show()
    qtbot.waitExposed(plotter)
    try:
        scene = HeadScene(plotter, head, shading="plain")
        scene.set_view("front")
        plotter.render()
        plain = np.array(plotter.screenshot(return_img=True), copy=True)
        scene.set_shading("skin")
        scene.set_contractions({"frontalis_r": 1.0, "frontalis_l": 1.0})
        plotter.render()
        skin = np.array(plotter.screenshot(return_img=True), copy=True)
        scene.set_skin_opacity(0.35)
        scene.set_visible("bones", True)
        plotter.render()
        translucent = np.array(plotter.screenshot(return_img=True), copy=True)
    finally:
        plotter.close()
    mask = plain[..., :3].astype(int).sum(axis=2) < 3 * 200          # the head against the default background
    assert 0.1 < mask.mean() < 0.8
    assert plain[mask].mean() > 60                                     # lit, not a black silhouette
    def diff(a, b):
        return np.abs(a[..., :3].astype(int) - b[..., :3].astype(int)).sum(axis=2)[mask].mean()
    assert diff(skin, plain) > 10.0
    assert diff(translucent, skin) > 10.0                              # the skull shows through


def test_viewer_renders_once_per_batch_and_builds_a_scene_off_the_gui_thread(qtbot, monkeypatch):
    """The workbench's viewer: pyvista's render after every actor is suppressed (one real render per batch of
    changes), and ``show_head(done=...)`` builds the HeadScene in a background thread, then reveals it."""
    import threading

    from workbench.gui.viewer import HeadViewer
    from workbench.render import scene as scene_mod

    head = load_reference("f")
    viewer = HeadViewer()
    viewer.widget.resize(360, 360)
    viewer.widget.show()
    qtbot.waitExposed(viewer.widget)
    renders = []
    viewer.plotter.ren_win.AddObserver("EndEvent", lambda *_: renders.append(1))
    built_in = []
    original = scene_mod.HeadScene.__init__

    def recording(self, *a, **k):
        built_in.append(threading.current_thread().name)
        original(self, *a, **k)

    monkeypatch.setattr(scene_mod.HeadScene, "__init__", recording)
    try:
        qtbot.wait(200)
        renders.clear()
        viewer.show_head(head)                        # ~12 actors added; pyvista alone would render after each
        qtbot.waitUntil(lambda: len(renders) >= 1, timeout=5000)
        qtbot.wait(200)
        assert len(renders) == 1, f"{len(renders)} renders for one scene build"
        assert built_in == [threading.main_thread().name]
        first = viewer.scene
        done = []
        moved = head.copy()
        moved.skin = head.skin.with_vertices(head.skin.vertices + [0.0, 0.0, 5.0])
        viewer.show_head(moved, done=done.append)
        assert viewer.scene is first                  # the old scene stays until the new one is ready
        qtbot.waitUntil(lambda: bool(done), timeout=20_000)
        assert done == [None] and built_in[-1].startswith("head-scene-build")
        assert viewer.scene is not first and viewer.scene.is_visible("skin")
        np.testing.assert_allclose(viewer.scene.head.skin.vertices, moved.skin.vertices)
        assert not any(a in viewer.plotter.renderer.actors.values() for a in first.actors.values())
        qtbot.wait(200)
        img = np.array(viewer.plotter.screenshot(return_img=True), copy=True)
        assert (img[..., :3].astype(int).sum(axis=2) > 3 * 120).mean() > 0.05   # the skin is drawn, lit
    finally:
        viewer.close()
