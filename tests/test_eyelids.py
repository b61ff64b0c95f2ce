"""The eyeball never shows through the lid skin: seen from the front, no eyeball lies in front of an outer lid (skin
facing away from the eye centre), only in the palpebral fissure, where the skin behind it is the socket lining or
the lids' inner face. On reference build 1.5 the lower lid beside each lateral canthus lay inside the eyeball: a
grey notch of 18-22 mm² per eye; the aged heads showed 8-40 mm². Build 1.6 wraps the lids round the seated eyeball
(tools/reference_eyes.py: wrap_lids)."""
from __future__ import annotations

import numpy as np
import pytest

from workbench.core.geometry.mesh import Mesh
from workbench.core.geometry.raycast import RayScene
from workbench.core.reference.heads import load_reference

STEP_MM = 0.2                 # frontal ray spacing: each ray stands for STEP_MM² of the picture
# Eye in view from the front in the fissure on build 1.5, per eye (all eye seen, less the notch through the lid).
FISSURE_MM2 = {"f": 150.5 - 21.7, "m": 112.3 - 17.9}


def eyeball_in_view(head) -> list[tuple[float, float]]:
    """Per eye (right, left): (the frontal area, mm², where a ray meets the eyeball before the skin and the skin
    behind it is outer lid: it faces away from the eye centre and lies within 4 mm of the eyeball; the frontal area
    where the eyeball is seen at all)."""
    skin = RayScene(head.skin)
    v, f = head.skin.vertices, head.skin.faces
    normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    side = head.eyes.vertex_data["side"]
    areas = []
    for k, centre in enumerate(head.eye_centres):
        radius = float(np.max(np.linalg.norm(head.eyes.vertices[side == k] - centre, axis=1)))
        eye = RayScene(Mesh(head.eyes.vertices, head.eyes.faces[np.all(side[head.eyes.faces] == k, axis=1)], "eye"))
        grid = np.arange(-1.3 * radius, 1.3 * radius, STEP_MM)
        xy = np.stack(np.meshgrid(grid, grid), -1).reshape(-1, 2) + centre[:2]
        origins = np.column_stack([xy, np.full(len(xy), centre[2] + 200.0)])
        down = np.broadcast_to([0.0, 0.0, -1.0], origins.shape)
        t_skin, tri = skin.cast(origins, down)
        t_eye, _ = eye.cast(origins, down)
        hit = origins + np.where(np.isfinite(t_skin), t_skin, 0.0)[:, None] * down
        outer = np.einsum("ij,ij->i", normals[np.maximum(tri, 0)], hit - centre) > 0.0
        near = np.linalg.norm(hit - centre, axis=1) < radius + 4.0
        through = (tri >= 0) & np.isfinite(t_eye) & (t_eye < t_skin) & outer & near
        seen = np.isfinite(t_eye) & (t_eye < t_skin)
        areas.append((float(through.sum()) * STEP_MM ** 2, float(seen.sum()) * STEP_MM ** 2))
    return areas


@pytest.mark.parametrize("sex", ["f", "m"])
def test_the_reference_eyeballs_stay_behind_their_lids(sex):
    (through_r, seen_r), (through_l, seen_l) = eyeball_in_view(load_reference(sex))
    assert max(through_r, through_l) <= 0.25, f"eyeball through the lids over {through_r}, {through_l} mm²"
    # and the fissure is not shut: the lids were not wrapped by burying the eye (build 1.6: 130.4 f, 98.4 m)
    assert min(seen_r, seen_l) > 0.95 * FISSURE_MM2[sex], f"only {seen_r}, {seen_l} mm² of eye in view"


@pytest.mark.slow
@pytest.mark.parametrize(("sex", "age"), [("f", 1.0), ("f", 3.0), ("f", 12.0), ("m", 1.0), ("m", 12.0)])
def test_aged_eyeballs_stay_behind_their_lids(sex, age):
    """The aging grows the eyes on their own curve and sets them back behind the lids (core/aging/eyes.py); what
    is left is a sliver at most 3 mm² per eye (build 1.6: 0.3-2.8; build 1.5: 8-40)."""
    from workbench.core.aging import age_head

    areas = [through for through, _ in eyeball_in_view(age_head(load_reference(sex), age).head)]
    assert max(areas) <= 3.0, f"eyeball through the lids over {areas} mm² (right, left) at {age} y"
