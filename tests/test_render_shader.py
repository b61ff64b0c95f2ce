"""The §4.4 skin shader: it compiles without VTK errors, changes the picture versus plain shading, and its
wrinkle maps respond to muscle contraction in the right places."""
from __future__ import annotations

import numpy as np
import pytest
import vtk

from workbench.core.reference.heads import load_reference
from workbench.render import skin_shader
from workbench.render.pictures import build_scene, offscreen_plotter, snapshot
from workbench.render.skin_maps import WRINKLES, compute_skin_maps, wrinkle_contraction
from workbench.render.views import project

SIZE = (400, 400)


@pytest.fixture(scope="module")
def head():
    return load_reference("f")


@pytest.fixture()
def vtk_messages():
    """Everything VTK reports (shader compile errors included) while the test runs."""
    window = vtk.vtkStringOutputWindow()
    previous = vtk.vtkOutputWindow.GetInstance()
    vtk.vtkOutputWindow.SetInstance(window)
    yield window
    vtk.vtkOutputWindow.SetInstance(previous)


@pytest.fixture(scope="module")
def frames(head):
    """Front pictures of one scene: plain, skin shader, and skin shader with each wrinkle kind contracted."""
    plotter = offscreen_plotter(SIZE)
    out = {}
    try:
        scene = build_scene(plotter, head, shading="plain")
        scene.set_view("front")
        out["plain"] = snapshot(plotter)
        scene.set_shading("skin")
        out["skin"] = snapshot(plotter)
        for k, name in enumerate(WRINKLES):
            strength = np.zeros(3)
            strength[k] = 1.0
            scene.set_wrinkles(strength)
            out[name] = snapshot(plotter)
        scene.set_wrinkles(np.zeros(3))
        out["relaxed"] = snapshot(plotter)
        lm = head.skin_landmark_positions()
        out["pixels"] = {n: project(plotter, lm[n][None])[0] for n in lm}
        # The fold may reach 8 mm above the ala and 15 mm below the mouth corner.
        out["pixels"]["fold_top"] = project(plotter, (lm["al_r"] + [0.0, 8.0, 0.0])[None])[0]
        out["pixels"]["fold_bottom"] = project(plotter, (lm["ch_r"] - [0.0, 15.0, 0.0])[None])[0]
    finally:
        plotter.close()
    return out


def _diff(a, b):
    return np.abs(a.astype(int) - b.astype(int)).sum(axis=2)


def test_skin_shader_compiles_and_renders_a_lit_head(head, vtk_messages):
    plotter = offscreen_plotter(SIZE)
    try:
        scene = build_scene(plotter, head, shading="skin")
        scene.set_wrinkles((1.0, 1.0, 1.0))
        scene.set_view("three-quarter", parallel=True)          # the orthographic branch of the shader too
        image = snapshot(plotter)
        assert skin_shader.has_skin_shader(scene.actors["skin"])
    finally:
        plotter.close()
    text = vtk_messages.GetOutput()
    assert "error" not in text.lower(), text[:2000]
    mask = image.astype(int).sum(axis=2) < 3 * 245
    assert mask.mean() > 0.1 and image[mask].mean() > 90        # a lit head, not a black one


def test_skin_shading_differs_from_plain_shading(frames):
    plain, skin = frames["plain"], frames["skin"]
    mask = plain.astype(int).sum(axis=2) < 3 * 245
    assert _diff(skin, plain)[mask].mean() > 10.0


def test_micro_structure_shows_in_a_close_up_and_follows_its_depth(head):
    """Close to the cheek (about 0.1 mm a pixel) the procedural relief adds fine-scale contrast."""
    from dataclasses import replace

    from workbench.core.geometry.mesh import closest_points
    from workbench.render.views import frame_camera

    lm = head.skin_landmark_positions()
    cheek = closest_points(head.skin, 0.5 * (lm["zy_r"] + lm["al_r"])[None])[2][0]   # onto the skin
    near = head.skin.vertices[np.linalg.norm(head.skin.vertices - cheek, axis=1) < 12.0]
    plotter = offscreen_plotter((300, 300))
    try:
        scene = build_scene(plotter, head)
        frame_camera(plotter, near, view="three-quarter", margin=1.0)
        relief = snapshot(plotter)
        scene.set_shader_params(replace(scene.params, micro_depth=0.0))
        smooth = snapshot(plotter)
    finally:
        plotter.close()

    def roughness(im):
        g = im.astype(float).mean(axis=2)
        return np.abs(4 * g[1:-1, 1:-1] - g[:-2, 1:-1] - g[2:, 1:-1] - g[1:-1, :-2] - g[1:-1, 2:]).mean()

    assert roughness(relief) > 2.0 * roughness(smooth)


def test_zero_wrinkles_restore_the_relaxed_picture(frames):
    assert _diff(frames["relaxed"], frames["skin"]).max() == 0


def test_forehead_wrinkles_change_only_the_forehead(frames):
    px = frames["pixels"]
    diff = _diff(frames["forehead"], frames["skin"])
    brow_row = min(px["en_r"][1], px["en_l"][1])               # rows above the inner canthi
    above, below = diff[: int(brow_row) - 5].sum(), diff[int(px["sn"][1]):].sum()
    assert above > 2000
    assert below < 0.02 * above


def test_crows_feet_appear_beside_the_outer_canthi(frames):
    px = frames["pixels"]
    diff = _diff(frames["crows_feet"], frames["skin"])
    rows, cols = np.nonzero(diff > 10)
    assert len(rows) > 30
    # Changed pixels lie lateral of the exocanthia (image x: right eye at the left of a frontal picture).
    right_ex, left_ex = px["ex_r"][0], px["ex_l"][0]
    lateral = (cols < right_ex + 3) | (cols > left_ex - 3)
    assert lateral.mean() > 0.9
    assert np.abs(rows - px["ex_r"][1]).mean() < 0.08 * SIZE[1]


def test_nasolabial_fold_lies_between_nose_and_mouth_corners(frames):
    px = frames["pixels"]
    diff = _diff(frames["nasolabial"], frames["skin"])
    rows, cols = np.nonzero(diff > 10)
    assert len(rows) > 30
    top, bottom = px["fold_top"][1], px["fold_bottom"][1]
    assert ((rows > top) & (rows < bottom)).mean() > 0.9
    assert (np.abs(cols - SIZE[0] / 2) > 0.5 * abs(px["al_l"][0] - px["al_r"][0]) * 0.8).mean() > 0.9


def test_wrinkle_maps_are_where_the_landmarks_say(head):
    maps = compute_skin_maps(head)
    v = head.skin.vertices
    lm = head.skin_landmark_positions()
    forehead = maps.wrinkle_weight[:, 0] > 0.5
    assert forehead.sum() > 20 and (v[forehead, 1] > lm["g"][1]).all()
    crows = maps.wrinkle_weight[:, 1] > 0.5
    assert crows.sum() > 4
    assert (np.abs(v[crows, 0]) > np.minimum(abs(lm["ex_r"][0]), abs(lm["ex_l"][0]))).all()
    # Gloss higher at pronasale than at the cheeks; bump mask lower on the lips than on the nose.
    def at(name):
        return np.argmin(np.linalg.norm(v - lm[name], axis=1))
    assert maps.maps[at("prn"), 0] > maps.maps[at("zy_r"), 0]
    assert maps.maps[at("sto"), 1] < maps.maps[at("prn"), 1]
    assert maps.maps[at("ex_r"), 3] < 0.1 and maps.maps[at("ex_l"), 3] > 0.9      # side: right 0, left 1


def test_wrinkle_contraction_follows_muscle_names_and_sides():
    right, left = wrinkle_contraction({"frontalis_r": 0.8, "orbicularis_oculi_l": 0.5, "zygomaticus_major_r": 1.4,
                                       "levator_labii_superioris_l": 0.3, "risorius_r": 1.0})
    assert np.allclose(right, [0.8, 0.0, 1.0]) and np.allclose(left, [0.0, 0.5, 0.3])
    right, left = wrinkle_contraction({"frontalis": 0.4})
    assert np.allclose(right, [0.4, 0, 0]) and np.allclose(left, [0.4, 0, 0])


def test_shader_sources_have_the_sections_vtk_needs():
    frag = dict(skin_shader.shader_sections("frag"))
    assert {"//VTK::Normal::Dec", "//VTK::UniformFlow::Impl", "//VTK::Normal::Impl", "//VTK::Light::Impl"} <= set(frag)
    assert "dFdx" in frag["//VTK::UniformFlow::Impl"] and "dFdx" not in frag["//VTK::Normal::Impl"]
    for uniform in skin_shader.UNIFORMS.values():                 # VTK declares these; we must not
        assert f"uniform float {uniform}" not in frag["//VTK::Normal::Dec"]


def test_shader_installs_on_a_plain_pyvista_actor_as_the_gui_makes_them(head, vtk_messages):
    from workbench.render.scene import polydata

    plotter = offscreen_plotter((200, 200))
    try:
        actor = plotter.add_mesh(polydata(head.skin.vertices, head.skin.faces), color="#e8b89a",
                                 smooth_shading=True)
        plotter.view_xy()
        before = snapshot(plotter)
        skin_shader.apply_skin_shader(actor, head=head)
        relaxed = snapshot(plotter)
        skin_shader.set_wrinkles(actor, (1.0, 1.0, 1.0))
        after = snapshot(plotter)
        skin_shader.remove_skin_shader(actor)
        back = snapshot(plotter)
    finally:
        plotter.close()
    assert "error" not in vtk_messages.GetOutput().lower()
    assert _diff(after, before).mean() > 3.0
    assert (_diff(after, relaxed) > 10).sum() > 100              # the wrinkle maps reached the swapped mapper
    assert _diff(back, before).mean() < 0.5 * _diff(after, before).mean()


def test_wrinkles_survive_a_switch_to_plain_and_back_and_remove_clears_the_plotter(head):
    plotter = offscreen_plotter((200, 200))
    try:
        scene = build_scene(plotter, head)
        scene.set_view("front")
        scene.set_contractions({"frontalis_r": 1.0, "frontalis_l": 1.0})
        wrinkled = snapshot(plotter)
        scene.set_shading("plain")
        plain = snapshot(plotter)
        scene.set_shading("skin")
        again = snapshot(plotter)
        assert _diff(wrinkled, plain).mean() > 3.0
        assert _diff(again, wrinkled).max() == 0
        scene.remove()
        assert not scene.actors and len(plotter.renderer.actors) == 0
    finally:
        plotter.close()
