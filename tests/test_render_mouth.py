"""The open mouth reads as a dark oral cavity (issue 18 item 4): the skin's mouth lining and the tongue are
drawn dark, the teeth keep their colour, and a closed mouth looks as it did before.

Real offscreen renders (EGL) of the reference head settled into jaw open. Pixels are classified by a second
render of the same posed meshes in flat, unlit label colours (the same camera and triangles, so the pixels
line up): inside the mouth (the tongue and the skin the cavity weight marks), teeth, lips (the lip tint map
where there is no cavity), a cheek patch."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from workbench.core.model.parts import JAW_PARTS
from workbench.core.reference.heads import load_reference
from workbench.core.simulation import Timeline, load_expression, simulate
from workbench.core.simulation.jaw import jaw_rotation
from workbench.render.mouth import OPEN_ACCESSIBILITY, accessibility, cavity_weight, tongue_shade
from workbench.render.pictures import offscreen_plotter, snapshot
from workbench.render.scene import HeadScene, polydata
from workbench.render.skin_maps import compute_skin_maps

SIZE = (480, 480)
LABELS = {"interior": (255, 0, 0), "teeth": (0, 0, 255), "lips": (0, 255, 0), "cheek": (255, 255, 0),
          "skin": (0, 255, 255)}


@pytest.fixture(scope="module")
def head():
    return load_reference()


@pytest.fixture(scope="module")
def jaw_open(head):
    anim = simulate(head, Timeline.expression(load_expression("jaw_open"), 0.8), seconds=0.8, fps=10)
    return anim.skin[-1], float(anim.jaw[-1])


def posed_parts(head, skin, jaw) -> dict:
    rot, t = jaw_rotation(head.jaw_hinge, jaw)
    parts = {"skin": skin}
    for part in ("upper_teeth", *JAW_PARTS):
        if head.part(part).n_vertices:
            moved = part in JAW_PARTS
            parts[part] = head.part(part).vertices @ rot.T + t if moved else head.part(part).vertices
    return parts


def render(head, parts: dict, mouth_shading=True, view="front", shading="skin", switch=None) -> np.ndarray:
    """A picture of the posed parts; ``switch``: shadings to go through first (the picture at the last)."""
    plotter = offscreen_plotter(SIZE)
    try:
        scene = HeadScene(plotter, head, shading=shading, mouth_shading=mouth_shading)
        scene.set_view(view)
        for part, v in parts.items():
            if part in dict(scene.part_layers()):
                scene.set_part_vertices(part, v)
        for other in switch or ():
            snapshot(plotter)
            scene.set_shading(other)
        return snapshot(plotter)
    finally:
        plotter.close()


def skin_labels(head) -> np.ndarray:
    """(V, 3) uint8 label colour of every skin vertex."""
    lm = head.skin_landmark_positions()
    p = head.skin.vertices
    cavity = cavity_weight(head)
    tint = compute_skin_maps(head).maps[:, 2]
    cheek_centre = lm["ch_r"] + np.array([-12.0, 14.0, 0.0])          # the cheek beside the nasolabial fold
    out = np.tile(np.array(LABELS["skin"], np.uint8), (len(p), 1))
    out[np.linalg.norm(p - cheek_centre, axis=1) < 12.0] = LABELS["cheek"]
    out[(tint > 0.9) & (cavity == 0)] = LABELS["lips"]
    out[cavity > 0.05] = LABELS["interior"]
    return out


def label_image(head, parts: dict, view="front") -> np.ndarray:
    """(H, W) label names per pixel ('' where the pixel is a blend of labels or background)."""
    plotter = offscreen_plotter(SIZE)
    try:
        scene = HeadScene(plotter, head)      # only for the camera: the same framing as `render`
        scene.set_view(view)
        camera = plotter.camera.copy()
        scene.remove()
        colours = {"skin": skin_labels(head), "upper_teeth": LABELS["teeth"], "lower_teeth": LABELS["teeth"],
                   "tongue": LABELS["interior"]}
        for part, v in parts.items():
            mesh = polydata(v, head.part(part).faces)
            c = colours.get(part)
            if c is None:
                continue
            if np.ndim(c) == 2:
                mesh.point_data["label"] = c
                plotter.add_mesh(mesh, scalars="label", rgb=True, lighting=False, show_scalar_bar=False)
            else:
                plotter.add_mesh(mesh, color=np.asarray(c) / 255, lighting=False)
        eyes = head.part("eyes")
        plotter.add_mesh(polydata(eyes.vertices, eyes.faces), color="black", lighting=False)
        plotter.camera = camera
        image = snapshot(plotter)
    finally:
        plotter.close()
    names = np.full(image.shape[:2], "", dtype=object)
    for name, colour in LABELS.items():
        names[np.all(image == colour, axis=2)] = name
    return names


def luminance(image: np.ndarray, where: np.ndarray) -> float:
    rgb = image[where].astype(float) / 255.0
    return float((rgb @ [0.2126, 0.7152, 0.0722]).mean())


@pytest.fixture(scope="module")
def open_mouth(head, jaw_open):
    parts = posed_parts(head, *jaw_open)
    return {"parts": parts, "labels": label_image(head, parts), "on": render(head, parts, True),
            "off": render(head, parts, False)}


def test_cavity_weight_marks_the_mouth_lining_only(head):
    w = cavity_weight(head)
    lm = head.skin_landmark_positions()
    rel = head.skin.vertices - lm["sto"]
    assert w.dtype == np.float32 and w.shape == (head.skin.n_vertices,)
    assert 0.0 <= w.min() and w.max() <= 1.0
    inside = w > 0.5
    assert inside.sum() > 100                                   # the mouth bag is large on the reference
    assert np.all(rel[inside, 2] < -1.0)                         # all of it behind the oral fissure
    half = 0.5 * np.linalg.norm(lm["ch_l"] - lm["ch_r"])
    assert np.all(np.abs(rel[inside, 0]) < 2.0 * half)
    # Only enclosed skin (almost no ray leaves the head from it at rest), none on the face's surface.
    weighted = np.flatnonzero(w > 0)
    assert accessibility(head.skin, weighted, head.skin.vertex_normals()).max() < OPEN_ACCESSIBILITY
    # Within 4 mm of each landmark and 8 mm from it along the skin (over mesh edges): the ball alone reaches
    # through thin tissue; on the build 1.3 heads the upper vestibule's lining lies 2.6 mm under the alar base.
    f = head.skin.faces
    e = np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    graph = coo_matrix((np.linalg.norm(np.diff(head.skin.vertices[e], axis=1)[:, 0], axis=1), (e[:, 0], e[:, 1])),
                       shape=(head.skin.n_vertices,) * 2)
    for name in ("prn", "ex_r", "ex_l", "en_r", "en_l", "al_r", "al_l", "sbal_r", "sbal_l", "ls", "li", "pg"):
        start = int(np.linalg.norm(head.skin.vertices - lm[name], axis=1).argmin())
        along = np.isfinite(dijkstra(graph, directed=False, indices=start, limit=8.0))
        ball = along & (np.linalg.norm(head.skin.vertices - lm[name], axis=1) < 4.0)
        assert ball.sum() >= 1 and w[ball].max() == 0.0, name


def test_no_landmarks_no_cavity(head):
    from types import SimpleNamespace

    bare = SimpleNamespace(skin=head.skin, skin_landmarks=SimpleNamespace(names=[]),
                           skin_landmark_positions=dict)
    assert not cavity_weight(bare).any()
    no_mouth = SimpleNamespace(skin=head.skin, skin_landmarks=head.skin_landmarks,
                               skin_landmark_positions=lambda: {"prn": head.skin.vertices[0]})
    assert not cavity_weight(no_mouth).any()


def test_tongue_darkens_towards_the_throat(head):
    shade = tongue_shade(head.part("tongue").vertices)
    tip = np.argmax(head.part("tongue").vertices[:, 2])
    back = np.argmin(head.part("tongue").vertices[:, 2])
    assert shade[back] < 0.5 * shade[tip] and shade.max() <= 1.0


def test_open_mouth_reads_dark(open_mouth):
    labels, on, off = open_mouth["labels"], open_mouth["on"], open_mouth["off"]
    where = {name: labels == name for name in ("interior", "teeth", "lips", "cheek")}
    for name, mask in where.items():
        assert mask.sum() > 150, f"too few {name} pixels ({mask.sum()}) to measure"
    lum = {name: luminance(on, mask) for name, mask in where.items()}
    before = {name: luminance(off, mask) for name, mask in where.items()}
    print("with mouth shading", lum, "without", before)
    assert lum["interior"] < 0.5 * lum["lips"]
    assert lum["interior"] < 0.4 * lum["cheek"]
    assert lum["interior"] < 0.6 * before["interior"]           # clearly darker than it was
    # Teeth keep their colour; lips and cheek are the same pixels as before.
    assert np.abs(on[where["teeth"]].astype(int) - off[where["teeth"]]).max() <= 2
    for name in ("lips", "cheek"):
        assert abs(lum[name] - before[name]) < 0.01


def test_closed_mouth_unchanged_except_at_the_lips(head):
    rest = posed_parts(head, head.skin.vertices, 0.0)
    on, off = render(head, rest, True), render(head, rest, False)
    changed = np.abs(on.astype(int) - off.astype(int)).max(axis=2) > 2
    labels = label_image(head, rest)
    lips = (labels == "lips") | (labels == "interior")
    from scipy.ndimage import binary_dilation

    near_lips = binary_dilation(lips, iterations=4)
    assert not (changed & ~near_lips).any(), f"{(changed & ~near_lips).sum()} pixels changed away from the lips"
    assert changed.sum() < 0.002 * changed.size


def test_plain_shading_darkens_the_cavity_too(head, open_mouth):
    parts, labels = open_mouth["parts"], open_mouth["labels"]
    on = render(head, parts, True, shading="plain")
    off = render(head, parts, False, shading="plain")
    inside, lips = labels == "interior", labels == "lips"
    print("plain: interior", luminance(on, inside), "lips", luminance(on, lips), "before", luminance(off, inside))
    assert luminance(on, inside) < 0.5 * luminance(on, lips)
    assert abs(luminance(on, lips) - luminance(off, lips)) < 0.01


def test_switching_shading_keeps_the_cavity(head, open_mouth):
    again = render(head, open_mouth["parts"], True, switch=("plain", "skin"))
    assert np.abs(again.astype(int) - open_mouth["on"]).max() <= 2


def test_male_reference_has_its_cavity_too():
    male = load_reference("m")
    w = cavity_weight(male)
    rel = male.skin.vertices - male.skin_landmark_positions()["sto"]
    # (the cavity's fading rim, w < 0.05, may reach the lip edge beside sto: one vertex, 0.8 mm, on build 1.5)
    assert (w > 0.5).sum() > 100 and np.all(rel[w > 0.05, 2] < 0.0)
