"""The scene and the skin shader inside a pyvistaqt QtInteractor, as the GUI embeds them (Xvfb, GLX)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyvistaqt")

from workbench.core.resources import load_reference  # noqa: E402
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
    diff = lambda a, b: np.abs(a[..., :3].astype(int) - b[..., :3].astype(int)).sum(axis=2)[mask].mean()
    assert diff(skin, plain) > 10.0
    assert diff(translucent, skin) > 10.0                              # the skull shows through
