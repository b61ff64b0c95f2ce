"""Deforming the whole head with a landmark warp (paper §5.2): identity, similarity, TPS, tissue depth scale."""
from __future__ import annotations

import numpy as np
import pytest

from workbench.core.errors import WarpError
from workbench.core.geometry.warp import SimilarityWarp, ThinPlateSpline
from workbench.core.model.deform import skull_targets
from workbench.core.model.head import PARTS
from workbench.core.reference.heads import load_reference


class Identity:
    def transform(self, points):
        return np.array(points, dtype=float)


@pytest.fixture(scope="module")
def head():
    return load_reference("f")


@pytest.fixture(scope="module")
def identity_warped(head):
    return head.warped(Identity())


def _similarity(scale: float, angle_deg: float = 0.0, shift=(0.0, 0.0, 0.0)) -> SimilarityWarp:
    src = np.random.default_rng(3).normal(size=(12, 3)) * 60.0
    a = np.radians(angle_deg)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    return SimilarityWarp(src, scale * src @ rot.T + np.asarray(shift))


def test_identity_warp_returns_the_head_unchanged(head, identity_warped):
    w = identity_warped
    for part in PARTS:
        assert np.abs(w.part(part).vertices - head.part(part).vertices).max() < 1e-9, part
        assert np.array_equal(w.part(part).faces, head.part(part).faces)
    assert np.abs(w.jaw_hinge - head.jaw_hinge).max() < 1e-9
    assert np.abs(w.eye_centres - head.eye_centres).max() < 1e-9
    a, b = w.landmark_positions(), head.landmark_positions()
    assert max(np.abs(a[k] - b[k]).max() for k in b) < 1e-9
    # muscles are rebuilt by open3d ray casts in float32, a few ulps at 50 mm (4e-6 mm each): 1e-4 mm
    # (measured 3.8e-6 mm with open3d 0.20 / numpy 2.4, exact with the versions the asset was built with)
    for m0, m1 in zip(head.muscles, w.muscles):
        assert np.abs(m0.fibres - m1.fibres).max() < 1e-4, m0.name
        assert np.abs(np.asarray(m0.origin) - np.asarray(m1.origin)).max() < 1e-4, m0.name


def test_warp_leaves_the_input_head_alone(head):
    before = head.skin.vertices.copy()
    head.warped(_similarity(1.1))
    assert np.array_equal(head.skin.vertices, before)


@pytest.mark.parametrize("scale", [0.8, 1.25])
def test_uniform_scale_scales_every_part_and_depth(head, scale):
    w = head.warped(_similarity(scale, angle_deg=20.0, shift=(5.0, -3.0, 7.0)))
    sim = _similarity(scale, angle_deg=20.0, shift=(5.0, -3.0, 7.0))
    for part in PARTS:
        assert np.abs(w.part(part).vertices - sim.transform(head.part(part).vertices)).max() < 1e-6, part
    assert np.abs(w.jaw_hinge - sim.transform(head.jaw_hinge)).max() < 1e-6
    assert np.abs(w.eye_centres - sim.transform(head.eye_centres)).max() < 1e-6
    d0, d1 = head.soft_tissue_depths(), w.soft_tissue_depths()
    assert max(abs(d1[k] / d0[k] - scale) for k in d0) < 1e-6
    assert len(w.muscles) == len(head.muscles)


def test_thickness_scale_moves_only_the_bone_at_that_pair(head):
    names, b_old, b_new = skull_targets(head, Identity(), {"pogonion": 1.5})
    moved = np.linalg.norm(b_new - b_old, axis=1)
    i = names.index("pogonion")
    d0 = head.soft_tissue_depths()["pogonion"]
    assert abs(moved[i] - 0.5 * d0) < 1e-6                      # the bone recedes by half the old depth
    assert np.delete(moved, i).max() < 1e-9
    w = head.warped(Identity(), thickness_scale={"pogonion": 1.5})
    # The bone TPS passes the landmark exactly; the landmark itself rides its triangle, within 0.5 mm.
    assert abs(w.soft_tissue_depths()["pogonion"] - 1.5 * d0) < 0.5
    assert np.array_equal(w.skin.vertices, head.skin.vertices)   # the skin stays; the bone moves
    assert w.thickness_scale["pogonion"] == pytest.approx(1.5)
    # The record compounds; the depth is relative to the current head, so a second 1.0 warp changes nothing.
    w2 = w.warped(Identity())
    assert abs(w2.soft_tissue_depths()["pogonion"] - w.soft_tissue_depths()["pogonion"]) < 1e-9


def test_thickness_scale_rejects_unknown_or_bad_values(head):
    with pytest.raises(WarpError, match="not paired"):
        head.warped(Identity(), thickness_scale={"rhinion": 1.2})
    with pytest.raises(WarpError, match="positive"):
        head.warped(Identity(), thickness_scale={"glabella": -1.0})


def test_landmark_tps_moves_skin_landmarks_to_their_targets_and_keeps_eyes_round(head):
    lm = head.skin_landmarks.array(head)
    # A smooth non-rigid change of shape (wider jaw, longer face, flatter back of the head).
    target = lm * np.array([1.06, 0.97, 1.02]) + 3.0 * np.sin(lm[:, [1, 2, 0]] / 40.0)
    tps = ThinPlateSpline(lm, target)
    w = head.warped(tps)
    # Landmarks ride their skin triangles: on target to within the warp's curvature over one triangle.
    assert np.abs(w.skin_landmarks.array(w) - target).max() < 0.2
    for k in (0, 1):
        sel = w.eyes.vertex_data["side"] == k
        r0 = np.linalg.norm(head.eyes.vertices[sel] - head.eye_centres[k], axis=1)
        r1 = np.linalg.norm(w.eyes.vertices[sel] - w.eye_centres[k], axis=1)
        assert np.std(r1 / r0) < 1e-9                                # a similarity: the eye stays a sphere
    # Tissue depths follow the local stretch, staying adult-plausible.
    d = w.soft_tissue_depths()
    assert all(1.5 < v < 25 for v in d.values())


def test_nan_warp_is_refused(head):
    class Broken:
        def transform(self, p):
            return np.full(np.shape(p), np.nan)

    with pytest.raises(WarpError, match="NaN"):
        head.warped(Broken())
