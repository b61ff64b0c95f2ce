"""The mouth in motion (issue 18 item 4): anatomical teeth and tongue on the reference heads, the lower teeth
following the mandible, an open mouth that looks like one and a smile that reads at a glance."""
from __future__ import annotations

import numpy as np
import pytest
import test_simulation

from workbench.core.simulation import Pose, load_expression
from workbench.core.simulation.jaw import jaw_rotation
from workbench.core.simulation.measures import mouth_opening

KNOWN = "known defect of the calibrated heads (build 1.5, docs/reference-head.md 'Known defects'): "

MIRROR = np.array([-1.0, 1.0, 1.0])
head, system = test_simulation.head, test_simulation.system     # the female head and its springs (module fixtures)


@pytest.fixture(scope="module", params=["f", "m"])
def any_head(request):
    from workbench.core.reference.heads import load_reference

    return load_reference(request.param)


def crowns(mesh) -> dict:
    """FDI number -> (centroid (3,), mesiodistal extent along the arch (mm)) of each tooth of a row."""
    out = {}
    for number in np.unique(mesh.vertex_data["tooth"]):
        v = mesh.vertices[mesh.vertex_data["tooth"] == number]
        out[int(number)] = v.mean(0), v
    return out


@pytest.mark.parametrize("part, quadrants", [("upper_teeth", (1, 2)), ("lower_teeth", (4, 3))])
def test_each_row_has_fourteen_crowns_along_a_symmetric_arch(any_head, part, quadrants, request):
    if any_head.sex == "m" and part == "lower_teeth":
        request.applymarker(pytest.mark.xfail(strict=True, reason=KNOWN + "the tooth arches were widened "
                                              "with the face: the lower molars sit outside the upper ones"))
    teeth = crowns(any_head.part(part))
    right, left = quadrants
    assert sorted(teeth) == sorted([10 * q + i for q in quadrants for i in range(1, 8)])
    c_r = np.array([teeth[10 * right + i][0] for i in range(1, 8)])     # central incisor to second molar
    c_l = np.array([teeth[10 * left + i][0] for i in range(1, 8)])
    assert np.allclose(c_r * MIRROR, c_l, atol=1e-9)                   # the left row mirrors the right
    assert (c_r[:, 0] < 0).all()                                        # subject's right is -x
    # Along the arch: each tooth further out and further back than the one before it (a horseshoe).
    assert (np.diff(-c_r[:, 0]) > 0).all() and (np.diff(c_r[:, 2]) < 0).all()
    assert -c_r[0, 0] < 6.0 and 20.0 < -c_r[-1, 0] < 35.0              # incisors at the midline, molars wide
    assert 30.0 < c_r[0, 2] - c_r[-1, 2] < 55.0                         # arch depth incisors -> second molars
    # The molars are the widest crowns, the incisors the thinnest labio-lingually.
    span = [np.ptp(teeth[10 * right + i][1][:, 0] ** 2 + teeth[10 * right + i][1][:, 2] ** 2) for i in (1, 6)]
    assert span[1] > span[0]


def test_upper_row_overlaps_the_lower_in_front(any_head):
    """Overjet: the upper central incisors stand in front of the lower ones, and above them."""
    up, lo = crowns(any_head.upper_teeth), crowns(any_head.lower_teeth)
    assert up[11][1][:, 2].max() > lo[41][1][:, 2].max() + 1.0
    assert up[11][1][:, 1].min() > lo[41][1][:, 1].min() + 5.0


def test_tongue_rests_on_the_mouth_floor_inside_the_lower_arch(any_head):
    tongue, lower = any_head.tongue.vertices, any_head.lower_teeth.vertices
    front = lower[np.abs(lower[:, 0]) < 6.0]
    assert tongue[:, 2].max() < front[:, 2].min() + 1.0                 # the tip behind the lower incisors
    assert tongue[:, 1].min() < lower[:, 1].max() - 8.0                 # its floor well below the lower crowns' tops
    assert np.abs(tongue[:, 0]).max() < np.abs(lower[:, 0]).max()
    # A smooth body: a closed surface, each edge used twice.
    f = any_head.tongue.faces
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    assert (np.unique(edges, axis=0, return_counts=True)[1] == 2).all()


def test_lower_teeth_and_tongue_follow_the_mandible(head):
    from workbench.core.simulation import Timeline, simulate

    anim = simulate(head, Timeline([0.0], [Pose(jaw=20.0)]), seconds=0.1, fps=10)
    opened = anim.head_at(head, -1)
    rot, t = jaw_rotation(head.jaw_hinge, 20.0)
    for part in ("mandible", "lower_teeth", "tongue"):
        assert np.allclose(opened.part(part).vertices, head.part(part).vertices @ rot.T + t)
    assert np.array_equal(opened.upper_teeth.vertices, head.upper_teeth.vertices)
    # The lower central incisors' edge drops by about the chord of a 20° turn about the hinge (~75 mm away),
    # the molars far less.
    def drop(number):
        sel = head.lower_teeth.vertex_data["tooth"] == number
        return head.lower_teeth.vertices[sel, 1].max() - opened.lower_teeth.vertices[sel, 1].max()

    assert drop(41) > 15.0 and drop(41) > 2.0 * drop(47)


def settled(system, name: str) -> tuple[np.ndarray, float]:
    """(skin (V, 3), jaw degrees) of a library expression settled for 2 s."""
    pose = load_expression(name)
    return test_simulation.settle(system, pose).skin, float(pose.jaw)


@pytest.fixture(scope="module")
def settled_library(system):
    return {name: settled(system, name) for name in ("smile", "broad_smile", "jaw_open", "surprise")}


def test_smile_moves_each_mouth_corner_as_far_as_a_posed_smile(head, settled_library):
    """A posed smile moves the mouth corners about 5-15 mm in 3-D motion capture (docs/performance.md, issue 18
    expressions); the lift is the largest part of it (before: 3.8 mm up, 5.7 out, so it read as neutral)."""
    skin, _ = settled_library["smile"]
    rest = head.skin_landmark_positions()
    moved = head.with_skin_vertices(skin).skin_landmark_positions()
    for side, outward in (("r", -1.0), ("l", 1.0)):
        d = moved[f"ch_{side}"] - rest[f"ch_{side}"]
        assert 5.0 < np.linalg.norm(d) < 15.0, (side, d)
        assert d[1] > 8.0 and outward * d[0] > 4.0 and d[2] < -2.5, (side, d)      # up, out, back
        assert d[1] > outward * d[0]                                                # more up than out
    assert np.linalg.norm(moved["ch_r"] * MIRROR - moved["ch_l"]) < 0.5        # the skull is not symmetric
    for name in ("ls", "li", "n", "g", "pg"):                                       # the midline stays put
        assert np.linalg.norm(moved[name] - rest[name]) < 2.0, name


@pytest.mark.parametrize("name, midline, edge", [("jaw_open", 18.0, 10.0), ("surprise", 11.0, 6.0)])
def test_open_mouth_parts_the_lips_cleanly(head, settled_library, name, midline, edge):
    """The lips part along the whole central mouth: no skin band crosses the opening, the upper lip stays
    over the upper incisors, the lower incisors show above the lower lip."""
    skin, jaw = settled_library[name]
    rest = head.skin_landmark_positions()
    half = 0.5 * (rest["ch_l"][0] - rest["ch_r"][0])
    gaps = np.array([mouth_opening(head, skin, jaw, x) for x in np.linspace(-0.6 * half, 0.6 * half, 9)])
    assert gaps[4] > midline, gaps
    assert (gaps > edge).all(), gaps
    moved = head.with_skin_vertices(skin).skin_landmark_positions()
    assert abs(moved["ls"][1] - rest["ls"][1]) < 1.5                      # the upper lip is not dragged down


@pytest.mark.parametrize("name", ["smile", "broad_smile", "jaw_open", "surprise"])
def test_no_tooth_through_the_lips(head, settled_library, name):
    import trimesh

    skin, jaw = settled_library[name]
    rest = head.skin_landmark_positions()
    rot, shift = jaw_rotation(head.jaw_hinge, jaw)
    # The lips, outside and inside, from the lower to the upper vermilion line (the lining of the vestibule
    # below rides 0.3 mm into the lower canines' root-and-gum band in a smile, out of sight).
    x = head.skin.vertices
    lips = (np.linalg.norm(x - rest["sto"], axis=1) < 25.0) & (x[:, 2] > rest["sto"][2] - 20.0) \
        & (x[:, 1] > rest["li"][1] - 2.0) & (x[:, 1] < rest["ls"][1] + 2.0)
    for part, turn in (("upper_teeth", False), ("lower_teeth", True)):
        mesh = head.part(part)
        v = mesh.vertices @ rot.T + shift if turn else mesh.vertices
        inside = trimesh.Trimesh(v, mesh.faces, process=False).contains(skin[lips])
        assert not inside.any(), (part, int(inside.sum()))
