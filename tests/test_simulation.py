"""Muscle-driven mass-spring animation on the reference head (paper §3, §4): rest stability, expressions, jaw,
transfer to derived heads, extremes and refusals."""
from __future__ import annotations

import numpy as np
import pytest

from workbench.core.errors import InputError
from workbench.core.geometry.warp import SimilarityWarp, ThinPlateSpline
from workbench.core.simulation import (
    Pose,
    Simulator,
    Timeline,
    TissueParameters,
    build_system,
    list_expressions,
    load_expression,
    parameters_for_head,
    simulate,
)
from workbench.core.simulation.jaw import MAX_OPENING

KNOWN = "known defect of the calibrated heads (build 1.5, docs/reference-head.md 'Known defects'): "


@pytest.fixture(scope="module")
def head():
    from workbench.core.reference.heads import load_reference

    return load_reference("f")


@pytest.fixture(scope="module")
def system(head):
    return build_system(head, parameters_for_head(head))


def landmark_moves(head, skin, names):
    """name -> displacement (3,) of a skin landmark between the rest skin and ``skin``."""
    rest = head.skin_landmark_positions()
    moved = head.with_skin_vertices(skin).skin_landmark_positions()
    return {n: moved[n] - rest[n] for n in names}


def settle(system, pose: Pose, steps: int = 250):
    sim = Simulator(system)
    c, jaw, shift = pose.arrays(system.layer.names)
    sim.set_controls(c, jaw, shift)
    sim.step(steps)
    return sim


@pytest.fixture(scope="module")
def smile(head, system):
    return landmark_moves(head, settle(system, load_expression("smile")).skin, ["ch_r", "ch_l", "n", "g"])


def test_rest_state_does_not_drift(head, system):
    sim = Simulator(system)
    sim.step(10_000)
    drift = np.linalg.norm(sim.skin - head.skin.vertices, axis=1)
    assert drift.max() < 0.01, f"largest drift {drift.max():.4f} mm after 10,000 steps at rest"
    assert np.isfinite(sim.x).all()


@pytest.mark.xfail(strict=True, reason=KNOWN + "the brow's tissue is 10-12 mm thick (6-9 mm on build 1.0), "
                   "held more loosely: the smile's orbicularis oculi moves glabella 0.66 mm (0.5 asked)")
def test_smile_lifts_and_draws_back_both_mouth_corners(smile):
    r, l = smile["ch_r"], smile["ch_l"]
    for d in (r, l):
        assert d[1] > 3.0, f"mouth corner rises only {d[1]:.2f} mm"
        assert d[2] < -3.0, f"mouth corner goes back only {-d[2]:.2f} mm"
    assert r[0] < -3.0 and l[0] > 3.0, (r, l)     # the mouth widens: each corner outwards on its own side
    mirrored = l * np.array([-1.0, 1.0, 1.0])
    for k in range(3):                             # each component mirror-symmetric within 10 %
        assert abs(r[k] - mirrored[k]) < 0.1 * max(abs(r[k]), abs(mirrored[k])), (k, r, l)
    # The upper face barely moves in a smile.
    assert np.linalg.norm(smile["n"]) < 0.5 and np.linalg.norm(smile["g"]) < 0.5


def folded_triangles(head, skin) -> np.ndarray:
    """Indices of skin triangles whose normal turned against their rest normal."""
    from workbench.core.simulation.measures import folded_triangles as folded

    return folded(head.skin.vertices, skin, head.skin.faces)


@pytest.mark.xfail(strict=True, reason=KNOWN + "10 of 16 expressions fold-free (12 asked): 0.14-0.2 mm2 "
                   "triangles inside the mouth corners in smile, fear and sadness; nose wings in disgust")
def test_expressions_fold_little_skin(head, system):
    """Every library expression at full strength, settled: bending, through-the-lip springs and the jaw-shared
    tissue frame keep folded skin to a few small triangles at the mouth corners (before: 6-106 per
    expression). Zero is not reached (docs/simulation.md, known limitations)."""
    area = 0.5 * np.linalg.norm(np.cross(*(head.skin.vertices[head.skin.faces[:, k]]
                                            - head.skin.vertices[head.skin.faces[:, 0]] for k in (1, 2))), axis=1)
    folded = {}
    for name in list_expressions():
        fl = folded_triangles(head, settle(system, load_expression(name)).skin)
        folded[name] = (len(fl), float(area[fl].sum()))
    assert folded["neutral"] == (0, 0.0)
    # Since the skin beside the tooth crowns is no longer held off the alveolar margin (issue 18): 14 of 17
    # without a fold, 4-7 small triangles in smile, broad smile and disgust (before: 8, at most 18).
    assert sum(n == 0 for n, _ in folded.values()) >= 12, folded
    for name, (n, a) in folded.items():
        assert n <= 10 and a < 10.0, (name, folded)
def test_jaw_opening_moves_the_chin_down_and_keeps_the_upper_face(head, system):
    sim = settle(system, Pose(jaw=20.0), steps=300)
    moves = landmark_moves(head, sim.skin, ["gn", "n", "g", "ex_r", "ex_l", "sto"])
    assert moves["gn"][1] < -10.0, moves["gn"]
    for name in ("n", "g", "ex_r", "ex_l"):
        assert np.linalg.norm(moves[name]) < 0.3, (name, moves[name])
    # The chin follows the mandible: close to the rigidly rotated rest chin.
    from workbench.core.simulation import rotate_mandible

    rest_gn = head.skin_landmark_positions()["gn"]
    rigid = rotate_mandible(rest_gn[None], head.jaw_hinge, 20.0)[0]
    assert np.linalg.norm(rest_gn + moves["gn"] - rigid) < 0.35 * np.linalg.norm(rigid - rest_gn)


def test_skin_stays_outside_the_bone(head, system):
    sim = settle(system, load_expression("broad_smile"))
    depth = np.einsum("ij,ij->i", sim.skin - sim._anchor, sim._normal)
    assert (depth >= system.clearance - 1e-6).all()


@pytest.mark.parametrize("kind", ["scaled", "warped"])
def test_same_smile_on_a_derived_head_scales_with_size(head, smile, kind):
    lm = head.skin_landmark_positions()
    names = list(lm)
    src = np.array([lm[n] for n in names])
    if kind == "scaled":
        factor = 1.15
        warp = SimilarityWarp(src, src * factor)
    else:                                 # a broader, shorter face: non-uniform, like a fitted or aged head
        stretch = src * np.array([1.12, 0.95, 1.0])
        warp = ThinPlateSpline(src, stretch, names=names)
    derived = head.warped(warp)
    d_lm = derived.skin_landmark_positions()
    factor = np.linalg.norm(d_lm["zy_r"] - d_lm["zy_l"]) / np.linalg.norm(lm["zy_r"] - lm["zy_l"])
    sys_d = build_system(derived, parameters_for_head(derived))
    moved = landmark_moves(derived, settle(sys_d, load_expression("smile")).skin, ["ch_r", "ch_l"])
    for side in ("ch_r", "ch_l"):
        a, b = smile[side], moved[side]
        cos = a @ b / np.linalg.norm(a) / np.linalg.norm(b)
        assert cos > 0.9, (side, a, b)
        ratio = np.linalg.norm(b) / np.linalg.norm(a)
        assert abs(ratio / factor - 1.0) < 0.15, (side, ratio, factor)


def test_young_child_moves_less(head):
    child = head.copy()
    child.metadata["muscle_strength_scale"] = 0.6
    full = build_system(head, parameters_for_head(head))
    weak = build_system(child, parameters_for_head(child))
    assert weak.params.strength_scale == pytest.approx(0.6)
    a = landmark_moves(head, settle(full, load_expression("smile")).skin, ["ch_r"])["ch_r"]
    b = landmark_moves(child, settle(weak, load_expression("smile")).skin, ["ch_r"])["ch_r"]
    assert 0.3 * np.linalg.norm(a) < np.linalg.norm(b) < 0.85 * np.linalg.norm(a)


def test_lip_protrusion_moves_the_lips_forward(head, system):
    oris = {"orbicularis_oris_upper": 0.8, "orbicularis_oris_lower": 0.8}
    plain = landmark_moves(head, settle(system, Pose(dict(oris))).skin, ["ls", "li"])
    forward = landmark_moves(head, settle(system, Pose(dict(oris), centres={k: 1.0 for k in oris})).skin,
                             ["ls", "li"])
    for name in ("ls", "li"):
        assert forward[name][2] > plain[name][2] + 1.0, (name, plain[name], forward[name])


def test_no_explosion_at_the_strongest_settings(head):
    lo, hi = TissueParameters.LIMITS["stiffness_scale"]
    params = TissueParameters(stiffness_scale=hi, strength_scale=TissueParameters.LIMITS["strength_scale"][1])
    system = build_system(head, params)
    sim = Simulator(system)                   # default dt, shortened to the stable limit of this stiffness
    assert sim.dt <= system.largest_stable_dt()
    sim.set_controls(np.ones(len(system.layer.names)), MAX_OPENING, np.ones(len(system.layer.names)))
    sim.step(600)
    energy = sim.kinetic_energy()
    sim.step(200)
    assert np.isfinite(sim.x).all()
    moved = np.linalg.norm(sim.skin - head.skin.vertices, axis=1)
    from workbench.core.simulation import rotate_mandible

    jaw_travel = np.linalg.norm(rotate_mandible(head.mandible.vertices, head.jaw_hinge, MAX_OPENING)
                                - head.mandible.vertices, axis=1).max()
    assert moved.max() < jaw_travel + 30.0, (moved.max(), jaw_travel)     # bounded by the bone's own travel
    assert sim.kinetic_energy() <= energy + 1e-9     # settling, not growing


def test_timeline_interpolates_smoothly_within_range(system):
    names = system.layer.names
    tl = Timeline([0.0, 0.2, 0.5], [Pose(), Pose({"zygomaticus_major_r": 1.0}, jaw=10), Pose(jaw=5)])
    t = np.linspace(0, 0.6, 61)
    c, jaw, _ = tl.sample(t, names)
    k = names.index("zygomaticus_major_r")
    assert c[0, k] == 0 and c[20, k] == pytest.approx(1.0) and c[50, k] == pytest.approx(0.0)
    assert (c >= 0).all() and (c <= 1).all()
    assert np.all(np.diff(c[:21, k]) >= -1e-12)              # monotone rise, no overshoot
    assert jaw[60] == pytest.approx(5.0) and jaw[20] == pytest.approx(10.0)
    assert np.diff(c[:3, k])[0] < np.diff(c[8:11, k]).mean()  # eases in


def test_expression_library_works_on_the_head(system):
    names = set(list_expressions())
    need = {"neutral", "smile", "broad_smile", "surprise", "anger", "sadness", "disgust", "fear", "jaw_open",
            "viseme_a", "viseme_e", "viseme_i", "viseme_o", "viseme_u", "viseme_mbp", "viseme_fv"}
    assert need <= names
    for name in names:
        pose = load_expression(name).validate(system.layer.names)
        assert pose.name == name
    assert load_expression("broad smile").name == "broad_smile"
    assert load_expression("viseme M/B/P").name == "viseme_mbp"


def test_every_expression_moves_the_face(head, system):
    for name in ("surprise", "sadness", "anger", "viseme_o"):
        sim = settle(system, load_expression(name), steps=150)
        assert np.linalg.norm(sim.skin - head.skin.vertices, axis=1).max() > 1.0, name


def test_surprise_raises_the_brows(head, system):
    moves = landmark_moves(head, settle(system, load_expression("surprise")).skin, ["os_r", "os_l", "gn"])
    assert moves["os_r"][1] > 1.0 and moves["os_l"][1] > 1.0
    assert moves["gn"][1] < -3.0                        # the jaw drops too


def test_simulate_gives_frames_in_head_order(head):
    anim = simulate(head, Timeline.expression(load_expression("smile"), 0.3), seconds=0.3, fps=20)
    assert anim.skin.shape == (7, head.skin.n_vertices, 3)
    assert np.allclose(anim.times, np.linspace(0, 0.3, 7))
    assert np.array_equal(anim.skin[0], head.skin.vertices)
    assert anim.dt <= anim.largest_stable_dt
    assert np.linalg.norm(anim.skin[-1] - anim.skin[0], axis=1).max() > 2.0


# -- refusals ---------------------------------------------------------------------------------------------
def test_unknown_expression_and_muscle_names(system):
    with pytest.raises(InputError, match="unknown expression 'grin'.*smile"):
        load_expression("grin")
    with pytest.raises(InputError, match="unknown muscle 'zygomatic_r'"):
        Pose({"zygomatic_r": 0.5}).validate(system.layer.names)
    with pytest.raises(InputError, match="unknown muscle"):
        Simulator(system).set_controls({"nope": 0.5})


@pytest.mark.parametrize("value", [-0.1, 1.2, float("nan")])
def test_contractions_outside_the_unit_interval(system, value):
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        Pose({"zygomaticus_major_r": value}).validate(system.layer.names)
    c = np.zeros(len(system.layer.names))
    c[0] = value
    with pytest.raises(InputError, match=r"\[0.0, 1.0\]"):
        Simulator(system).set_controls(c)


def test_unstable_time_step_is_refused_with_the_limit(system):
    limit = system.largest_stable_dt()
    with pytest.raises(InputError, match=f"largest stable step is {limit * 1000:.3g} ms"):
        Simulator(system, dt=1.5 * limit)
    assert Simulator(system, dt=0.95 * limit).dt == pytest.approx(0.95 * limit)


def test_stable_limit_is_real(head, system):
    """Just above the limit the undamped leapfrog blows up; just below it stays bounded (the limit is tight)."""
    params = system.params.with_changes(damping=5.0)
    sys_u = build_system(head, params)
    limit = sys_u.largest_stable_dt()
    kick = np.random.default_rng(1).normal(0, 0.01, (sys_u.n_dyn, 3))
    results = {}
    for f in (0.98, 1.3):
        sim = Simulator(sys_u, dt=0.98 * limit)
        sim.dt = f * limit                    # bypass the refusal on purpose
        sim.x += kick
        with np.errstate(all="ignore"):
            try:
                sim.step(400)
                results[f] = np.abs(sim.x - sys_u.rest).max()
            except InputError:
                results[f] = np.inf
    assert results[0.98] < 1.0
    assert results[1.3] > 100.0


def test_missing_or_inconsistent_muscle_data(head):
    bare = head.copy()
    bare.muscles = []
    with pytest.raises(InputError, match="no muscles"):
        build_system(bare)
    broken = head.copy()
    broken.muscles[0].fibres = broken.muscles[0].fibres[:, :1]
    with pytest.raises(InputError, match=f"muscle '{broken.muscles[0].name}' has fibres of shape"):
        build_system(broken)
    foreign = head.copy()
    foreign.muscles[3].insertion = foreign.muscles[3].insertion + foreign.skin.n_vertices
    with pytest.raises(InputError, match="belongs to another mesh"):
        build_system(foreign)
    unmerged = head.copy()
    unmerged.muscles[5].merged_with = ["no_such_muscle"]
    with pytest.raises(InputError, match="merged with 'no_such_muscle'"):
        build_system(unmerged)


def test_bad_run_lengths(head):
    tl = Timeline.expression(load_expression("smile"), 1.0)
    with pytest.raises(InputError, match="--seconds"):
        simulate(head, tl, seconds=0)
    with pytest.raises(InputError, match="--fps"):
        simulate(head, tl, seconds=1, fps=0)
    with pytest.raises(InputError, match="strictly increasing"):
        Timeline([0.0, 0.5, 0.5], [Pose(), Pose(), Pose()])
    with pytest.raises(InputError, match="jaw opening"):
        Pose(jaw=80).validate([])


def test_compiled_and_numpy_steps_agree(system):
    from workbench.core.simulation import kernels

    if not kernels.AVAILABLE:
        pytest.skip("numba is not installed; only the numpy/scipy integrator runs")
    c, jaw, shift = load_expression("broad_smile").arrays(system.layer.names)
    out = []
    for compiled in (False, True):
        sim = Simulator(system, compiled=compiled)
        assert sim.compiled is compiled
        sim.set_controls(c, 15.0, shift)
        sim.step(120)
        out.append((sim.x.copy(), sim.v.copy()))
    assert np.abs(out[0][0] - out[1][0]).max() < 1e-8
    assert np.abs(out[0][1] - out[1][1]).max() < 1e-6
    assert np.abs(out[0][0] - system.rest).max() > 5.0       # and they did move


def test_smile_on_an_aged_child_head(head, smile):
    """The aging step's head (age 5) smiles with the same muscles: same direction, magnitude scaled by its size
    and by the strength factor the aging step wrote (paper §8). The size is the mouth's (ch_r-ch_l): the child's
    face is not a scaled adult's (on build 1.3: mouth 0.79, zygion breadth 0.90 of the adult's) and at full
    strength its corners move 0.77 of the adult's. Measured by the zygion breadth this held only while the
    adult's corners were held off the alveolar bone (docs/simulation.md)."""
    from workbench.core.aging import age_head

    child = age_head(head, 5.0).head
    strength = child.metadata["muscle_strength_scale"]
    assert 0.6 < strength < 1.0
    system = build_system(child, parameters_for_head(child))
    assert system.params.strength_scale == pytest.approx(strength)
    moved = landmark_moves(child, settle(system, load_expression("smile")).skin, ["ch_r", "ch_l"])
    lm, c_lm = head.skin_landmark_positions(), child.skin_landmark_positions()
    size = np.linalg.norm(c_lm["ch_r"] - c_lm["ch_l"]) / np.linalg.norm(lm["ch_r"] - lm["ch_l"])
    for side in ("ch_r", "ch_l"):
        a, b = smile[side], moved[side]
        assert a @ b / np.linalg.norm(a) / np.linalg.norm(b) > 0.9
        ratio = np.linalg.norm(b) / np.linalg.norm(a)
        assert abs(ratio / (size * strength) - 1.0) < 0.15, (ratio, size, strength)
