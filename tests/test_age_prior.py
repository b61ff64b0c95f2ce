"""The age shape prior (MakeHuman's age targets): a young child gets a child's face between the landmarks while
the tabulated distances stay met."""
import numpy as np
import pytest

from workbench.core.aging import age_head
from workbench.core.aging.prior import MAX_PRIOR_MM, keep_landmarks, load_prior
from workbench.core.reference.heads import load_reference


def _bridge_depth(head) -> float:
    """How far the nasal dorsum stands in front of the n-prn chord, halfway down (mm; negative: a low bridge)."""
    lm = head.skin_landmark_positions()
    n, p = lm["n"], lm["prn"]
    v = head.skin.vertices[np.abs(head.skin.vertices[:, 0]) < 1.5]
    axis = (p - n) / np.linalg.norm(p - n)
    t = (v - n) @ axis / np.linalg.norm(p - n)
    sel = v[(t > 0.3) & (t < 0.7)]
    off = sel - (n + np.outer((sel - n) @ axis, axis))
    return float(off[:, 2].max())


def _cheek(head) -> float:
    """How far the cheek stands in front of the middle of the zy-ch line (mm), both sides averaged."""
    lm, v = head.skin_landmark_positions(), head.skin.vertices
    out = []
    for s in "rl":
        m = 0.5 * (lm[f"zy_{s}"] + lm[f"ch_{s}"])
        out.append(v[np.linalg.norm(v[:, :2] - m[:2], axis=1) < 6][:, 2].max() - m[2])
    return float(np.mean(out))


@pytest.mark.parametrize("sex", ["f", "m"])
def test_the_bundled_prior_covers_every_skin_vertex_of_the_reference(sex):
    ref = load_reference(sex)
    prior = load_prior(sex)
    assert prior is not None
    offsets = prior.offsets(ref.skin, 25.0, 3.0)
    assert offsets is not None and offsets.shape == ref.skin.vertices.shape
    assert np.abs(prior.offsets(ref.skin, 25.0, 25.0)).max() < 1e-9          # no age change, no shape change


@pytest.mark.slow
@pytest.mark.parametrize("sex", ["f", "m"])
def test_a_three_year_old_gets_a_low_nasal_bridge_and_full_cheeks(sex):
    ref = load_reference(sex)
    with_prior, without = age_head(ref, 3.0), age_head(ref, 3.0, shape_prior=False)
    assert _bridge_depth(with_prior.head) < _bridge_depth(without.head) - 1.5
    assert _cheek(with_prior.head) > _cheek(without.head) + 1.0
    # The tables still rule: every hard distance is met as closely as without the prior.
    worst = max(abs(t.achieved - t.target) for t in with_prior.targets if t.hard)
    assert worst < 0.5
    lm_with, lm_without = with_prior.head.skin_landmarks.array(with_prior.head), \
        without.head.skin_landmarks.array(without.head)
    assert np.linalg.norm(lm_with - lm_without, axis=1).max() < 0.5
    moved = np.linalg.norm(with_prior.head.skin.vertices - without.head.skin.vertices, axis=1)
    assert 2.0 < moved.max() < 2 * MAX_PRIOR_MM
    assert with_prior.head.metadata["history"][-1]["shape_prior"] is True


def test_keep_landmarks_leaves_every_landmark_in_place():
    ref = load_reference("f")
    sp = ref.skin_landmarks.points
    rng = np.random.default_rng(1)
    r = rng.normal(0, 3.0, ref.skin.vertices.shape)
    corners = ref.skin.faces[sp.triangles]
    keep_landmarks(r, corners, sp.barycentric, passes=20)
    moved = np.einsum("nk,nkd->nd", sp.barycentric, r[corners])
    assert np.abs(moved).max() < 1e-3 and np.abs(r).max() > 1.0
