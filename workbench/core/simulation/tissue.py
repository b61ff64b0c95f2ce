"""The mass-spring tissue (paper §3, §4.2): skin point masses, edge springs, skull anchors, volume springs,
muscle drive and attachment springs, the muscle axis springs, and the skull non-penetration constraint data.

State: dynamic particles X = [skin vertices (V); muscle nodes (M)]. Kinematic points (moved by the controls,
not by forces) Kin = [bone anchors (V); tether targets (V); linear-muscle origins (O); drive targets (M)].
Two spring families, each as a sparse incidence over X plus one over Kin:
  * length springs (skin edges, muscle axes, merged-muscle couplings): f = k (1 - L0/|d|) d, d = Dx X + Dk Kin;
  * zero-length springs with a rest offset (skull tethers, skin-to-muscle attachments):
    f = k (Dx X + Dk Kin - O); linear, so their force is one sparse product A X + r.
Skin bending is the linear (quadratic-energy) bending model: E = k_b/2 Σ |L x - δ|², L the umbrella operator
(vertex minus the mean of its neighbours), δ its value at rest (turned with the jaw): a fold or crumple changes L x
sharply, a smooth stretch hardly at all. Its force -k_b Lᵀ(L x - δ) is two products with the sparse L.
Two per-particle terms need no matrix: the volume springs along each skin vertex's bone normal (they keep the
tissue thickness, and so its volume) and the drive springs pulling each muscle node to its contracted shape
with a stiffness that grows with the activation (a relaxed muscle is soft and follows the skin).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from workbench.core.errors import InputError
from workbench.core.geometry.mesh import closest_points
from workbench.core.geometry.mesh import unique_edges as skin_edges  # the spring edges are the skin mesh's edges
from workbench.core.geometry.raycast import RayScene
from workbench.core.model.dentition import with_permanent_teeth
from workbench.core.simulation.jaw import hinge_axis, turn_vectors
from workbench.core.simulation.muscle_layer import MAX_ACTIVATION, MuscleLayer, build_muscle_layer
from workbench.core.simulation.parameters import TissueParameters

SHEAR_RANGE = (0.5, 2.0)        # limits of the thickness factor on the skull tethers
CORNER_RADIUS, CORNER_ROUNDS = 16.0, 60   # mm, neighbour averages: the jaw share relaxed around the mouth corners
FLAP_REACH = 16.0               # mm: thickest flap (lip, cheek over the mouth corner) tied through its thickness
MIN_DEPTH_KEPT = 0.6            # the skin keeps at least this share of a thin tissue layer
ALVEOLAR_REACH = 10.0           # mm (× head scale): bone this close to a tooth lies under gums, not under skin
ALVEOLAR_VERTICAL = 0.7         # share of the skin's offset from that bone that is vertical: beside the crowns
MODIOLUS_RADIUS = 10.0          # mm (× head scale): skin over alveolar bone this near a mouth corner is beside crowns


@dataclass
class SpringSystem:
    n_skin: int
    n_dyn: int
    layer: MuscleLayer
    params: TissueParameters
    rest: np.ndarray             # (N, 3) dynamic particles at rest
    mass: np.ndarray             # (N,)
    kin_rest: np.ndarray         # (K, 3)
    kin_mandible: np.ndarray     # (K,) bool: follows the jaw
    drive_slice: slice           # where the drive targets sit in Kin
    # length springs
    dx1: sp.csr_matrix
    dx1_t: sp.csr_matrix
    dk1: sp.csr_matrix
    k1: np.ndarray
    len1: np.ndarray             # rest lengths at zero contraction
    axis_slice: slice            # rows of the muscle axis springs (their rest length contracts)
    # zero-length springs with offsets
    dx2: sp.csr_matrix
    dk2: sp.csr_matrix
    k2: np.ndarray
    off2: np.ndarray             # (E2, 3) rest offsets
    off2_mandible: np.ndarray    # (E2,) offsets that turn with the jaw
    a2: sp.csr_matrix            # Dx2ᵀ K2 Dx2
    # Skin bending.
    lap: sp.csr_matrix           # (V, V) umbrella operator L
    lap_t: sp.csr_matrix         # its transpose
    bend_k: float                # k_b
    bend_delta: np.ndarray       # (V, 3) umbrella vectors δ = L x at rest
    edge_a: np.ndarray           # (E,) ends of the skin-edge and through-flap springs (the first E rows of dx1),
    edge_b: np.ndarray           #      for the compiled kernel's two-particle loop
    # Volume springs keep, and the skull constraint bounds, each vertex's height over its bone anchor
    # along the outward skin normal at rest (turned with the jaw for mandible-anchored skin).
    normal: np.ndarray           # (V, 3)
    depth: np.ndarray            # (V,) rest height over the bone anchor
    volume_on: np.ndarray        # (V,) bool: the bone lies behind the skin here
    clearance: np.ndarray        # (V,) least height; -inf where unconstrained
    skin_on_mandible: np.ndarray  # (V,) bool
    home_weight: np.ndarray      # (V,) how far each vertex's rest place (its tether target) turns with the jaw
    home_slice: slice            # where the tether targets sit in Kin
    jaw_hinge: np.ndarray
    node_stiffness: np.ndarray   # (M,) passive spring stiffness on each muscle node (for its damping)
    _dt_limit: float | None = None

    def largest_stable_dt(self) -> float:
        """2/ω_max of the leapfrog scheme: ω_max² = λ_max(M⁻¹L), L = Σ k c cᵀ (+ volume and drive terms).

        The stiffness matrix of the 3-D springs is bounded by L ⊗ I at every state (d̂d̂ᵀ ≤ I and the
        geometric term k(1 - L0/|d|) ≤ k), so the bound holds for any deformation; drive springs count at
        full activation. λ_max comes from ARPACK (Gershgorin's row sums if it does not converge).
        """
        if self._dt_limit is None:
            lap = (self.dx1.T @ sp.diags(self.k1) @ self.dx1 + self.a2).tocsr()
            lap = lap + sp.block_diag([self.bend_k * (self.lap_t @ self.lap),
                                       sp.csr_matrix((self.n_dyn - self.n_skin,) * 2)])
            diag = np.zeros(self.n_dyn)
            diag[: self.n_skin] = self.params.stiffness("volume_stiffness")
            diag[self.n_skin:] = self.params.stiffness("muscle_drive_stiffness") * MAX_ACTIVATION
            lap = lap + sp.diags(diag)
            scale = sp.diags(1.0 / np.sqrt(self.mass))
            from scipy.sparse.linalg import ArpackNoConvergence, eigsh

            # A seeded start vector: ARPACK's default is random, which moved the step (and every result after
            # it) by ~1e-13 from run to run, so a replay was reproduced but not bit-identical.
            start = np.random.default_rng(0).standard_normal(lap.shape[0])
            try:
                lam = float(eigsh(scale @ lap @ scale, k=1, which="LA", tol=1e-4, maxiter=5000, v0=start,
                                  return_eigenvectors=False)[0]) * 1.01
            except ArpackNoConvergence:      # the always-valid Gershgorin bound instead
                lam = float((abs(lap).sum(axis=1).A1 / self.mass).max())
            self._dt_limit = 2.0 / np.sqrt(lam) if lam > 0 else np.inf
        return self._dt_limit


def _incidence(n_rows: int, n_cols: int, entries) -> sp.csr_matrix:
    """Sparse matrix from a list of (row ids, column ids, coefficients) triples."""
    r = np.concatenate([np.asarray(e[0]).ravel() for e in entries]) if entries else np.zeros(0, np.int64)
    c = np.concatenate([np.asarray(e[1]).ravel() for e in entries]) if entries else np.zeros(0, np.int64)
    v = np.concatenate([np.broadcast_to(e[2], np.shape(e[0])).ravel() for e in entries]) if entries \
        else np.zeros(0)
    return sp.csr_matrix((v.astype(float), (r, c)), shape=(n_rows, n_cols))


def umbrella_operator(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """L = I - D⁻¹A over the mesh edges: each vertex minus the mean of its edge neighbours."""
    e = skin_edges(faces)
    adj = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), (n, n)).tocsr()
    deg = np.asarray(adj.sum(axis=1)).ravel()
    return (sp.identity(n, format="csr") - sp.diags(1.0 / np.maximum(deg, 1.0)) @ adj).tocsr()


def flap_pairs(skin, reach: float) -> np.ndarray:
    """(P, 2) skin vertex pairs across thin flaps (lips, nose wings, lids): each vertex to the nearest corner of
    the skin triangle its inward normal ray meets from behind within ``reach`` mm, the flap's other side."""
    x, f = skin.vertices, skin.faces
    normal = skin.vertex_normals()
    start = x - 0.05 * normal                       # just inside, so the vertex's own triangles are not hit
    t, tri = RayScene(skin).cast(start, -normal)
    ok = np.flatnonzero(np.isfinite(t) & (t < reach))
    fn = np.cross(x[f[tri[ok], 1]] - x[f[tri[ok], 0]], x[f[tri[ok], 2]] - x[f[tri[ok], 0]])
    ok = ok[np.einsum("ij,ij->i", fn, normal[ok]) < 0]          # met from behind: the flap's far side
    point = start[ok] - t[ok, None] * normal[ok]
    corners = f[tri[ok]]
    near = corners[np.arange(len(ok)), np.linalg.norm(x[corners] - point[:, None], axis=2).argmin(1)]
    pairs = np.unique(np.sort(np.stack([ok, near], axis=1), axis=1), axis=0)
    return pairs[pairs[:, 0] != pairs[:, 1]]


def bone_anchors(head, teeth: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per skin vertex: the closest hard-tissue point, whether it moves with the mandible, whether it is a tooth.

    Hard tissue is the skull and the mandible and, with ``teeth``, the tooth rows (upper with the skull, lower
    with the mandible): skin whose nearest hard tissue is a crown (the inner lips in front of the incisors)
    keeps its tissue height over the crown and is held off it, so no tooth comes through the lips.
    """
    for part in ("skull", "mandible"):
        mesh = head.part(part)
        if mesh.n_vertices == 0 or mesh.n_faces == 0:
            raise InputError(f"the head has an empty {part} mesh; the skin cannot be attached to bone.")
    skin = head.skin.vertices
    parts = [("skull", False), ("mandible", True)]
    if teeth:
        parts += [(p, jaw) for p, jaw in (("upper_teeth", False), ("lower_teeth", True))
                  if head.part(p).n_vertices and head.part(p).n_faces]
    points = np.stack([closest_points(head.part(p), skin)[2] for p, _ in parts])        # (P, V, 3)
    nearest = np.linalg.norm(points - skin[None], axis=2).argmin(0)
    on_jaw = np.array([jaw for _, jaw in parts])[nearest]
    return points[nearest, np.arange(len(skin))], on_jaw, nearest >= 2


def alveolar_skin(head, anchors: np.ndarray, on_tooth: np.ndarray, reach: float) -> np.ndarray:
    """(V,) bool: skin beside the tooth crowns, whose nearest hard tissue is the alveolar margin above it (upper
    jaw) or below it (lower jaw): alveolar bone within ``reach`` mm of a tooth, the skin offset from it mostly
    vertically (more than ALVEOLAR_VERTICAL of the offset).

    Between that skin and the bone lie the crowns, the gums and the vestibule, which the spring model does not
    hold (the reference build exempts the same bone from its skin clearance, docs/reference-head.md). Held off
    the margin, the mouth corners, whose nearest bone is the maxilla's alveolar edge 6 mm above them, were
    propped from below and a smile could lift them only ~4 mm. Within MODIOLUS_RADIUS of a mouth corner the
    offset may point any way: on the calibrated heads (build 1.3) the corner lies level with the canine's
    alveolar bone, lateral and in front of it, and held off it the corner went back 1.6 mm in a smile, not 4.
    Skin in front of the alveolar bone elsewhere (the lips over the jaws) keeps its constraint, so a moved jaw
    still carries the lips.
    """
    crowns = with_permanent_teeth(head)        # a child's alveolar bone reaches where its unerupted crowns lie
    teeth = [crowns.part(p).vertices for p in ("upper_teeth", "lower_teeth") if crowns.part(p).n_vertices]
    if not teeth:
        return np.zeros(len(anchors), bool)
    offset = head.skin.vertices - anchors
    vertical = np.abs(offset[:, 1]) > ALVEOLAR_VERTICAL * np.linalg.norm(offset, axis=1)
    corner = _near_mouth_corners(head, MODIOLUS_RADIUS * reach / ALVEOLAR_REACH)
    return (cKDTree(np.vstack(teeth)).query(anchors)[0] < reach) & ~on_tooth & (vertical | corner)


def _size_scale(head) -> float:
    """The head's breadth relative to the muscle table's reference face (1.0 when it cannot be measured)."""
    try:
        from workbench.core.model.muscles import head_scale

        return float(head_scale(head))
    except (ImportError, AttributeError, InputError):   # a head without landmarks: no scaling
        return 1.0


def jaw_weights(head, on_mandible: np.ndarray, depth: np.ndarray, rounds: int = 3) -> np.ndarray:
    """Per skin vertex, the share of the jaw's motion its rest place follows.

    Skin lying on the mandible (nearest bone, within 3 median tissue depths: lips and chin, not the neck
    below) follows it fully; the share is then smoothed over the mesh (``rounds`` neighbour
    averages) so the border to the skin over the skull does not tear. The reference's own skinning weights
    (``skin_fields['jaw_weight']``, carried by every derived head) raise it where they are larger (chin, neck);
    they are not used alone because they leave the lower lip on the skull. Around the mouth corners, where
    the upper and lower lip meet, the share is relaxed much further (a harmonic blend within
    ``CORNER_RADIUS``): a sharp step there folds the corner's small triangles over as the mouth opens.
    """
    faces = head.skin.faces
    n = len(on_mandible)
    e = skin_edges(faces)
    adj = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), (n, n)).tocsr()
    adj = adj + sp.identity(n, format="csr")
    avg = sp.diags(1.0 / np.asarray(adj.sum(axis=1)).ravel()) @ adj
    w = (on_mandible & (depth < 3.0 * np.median(depth)) & ~_upper_lip(head)).astype(float)
    for _ in range(rounds):
        w = avg @ w
    rig = (head.skin_fields or {}).get("jaw_weight") if hasattr(head, "skin_fields") else None
    if rig is not None and np.shape(rig) == (n,) and np.isfinite(rig).all():
        w = np.maximum(w, np.asarray(rig, dtype=float))
    corner = _near_mouth_corners(head, CORNER_RADIUS * _size_scale(head))
    if corner.any():
        fixed = w.copy()
        for _ in range(CORNER_ROUNDS):
            w = np.where(corner, avg @ w, fixed)
    return np.clip(w, 0.0, 1.0)


def _upper_lip(head) -> np.ndarray:
    """(V,) bool: skin of the upper lip, outside and inside: between the mouth corners and above the oral
    fissure (the line ch_r - sto - ch_l). Its nearest bone is often the mandible's alveolar crest behind the
    closed lips, which gave the upper lip up to the whole of the jaw's motion: it slid 5 mm down over the
    upper incisors when the mouth opened (none where the landmarks are missing)."""
    skin = head.skin.vertices
    try:
        lm = head.skin_landmark_positions()
        ch_r, sto, ch_l = lm["ch_r"], lm["sto"], lm["ch_l"]
    except (KeyError, AttributeError, InputError):
        return np.zeros(len(skin), bool)
    fissure = np.interp(skin[:, 0], [ch_r[0], sto[0], ch_l[0]], [ch_r[1], sto[1], ch_l[1]])
    return (skin[:, 0] > ch_r[0]) & (skin[:, 0] < ch_l[0]) & (skin[:, 1] > fissure + 0.25)


def _near_mouth_corners(head, radius: float) -> np.ndarray:
    """(V,) bool: skin vertices within ``radius`` of either mouth corner (none if the landmarks are missing)."""
    skin = head.skin.vertices
    try:
        lm = head.skin_landmark_positions()
        corners = np.array([lm["ch_r"], lm["ch_l"]])
    except (KeyError, AttributeError, InputError):
        return np.zeros(len(skin), bool)
    return (np.linalg.norm(skin[:, None] - corners[None], axis=2) < radius).any(1)


def build_system(head, params: TissueParameters | None = None) -> SpringSystem:
    """Assemble the springs, masses and constraints of ``head`` (kept fixed while it is animated)."""
    params = (params or TissueParameters()).validated()
    head.skin.validate("the head's skin")
    hinge_axis(head.jaw_hinge)
    skin = head.skin.vertices
    V = len(skin)
    layer = build_muscle_layer(head.muscles, skin, size_scale=_size_scale(head))
    M, O = layer.n_nodes, len(layer.origins)
    N = V + M
    anchors, on_mandible, on_tooth = bone_anchors(head)
    alveolar = alveolar_skin(head, anchors, on_tooth, ALVEOLAR_REACH * _size_scale(head))
    # Kinematic points.
    kin_rest = np.concatenate([anchors, skin, layer.origins, layer.rest])
    org_jaw = np.asarray([head.muscles[k].bone == "mandible" for k in layer.origin_muscle], bool)
    kin_mandible = np.concatenate([on_mandible, np.zeros(V, bool), org_jaw, layer.node_mandible])
    home_weight = jaw_weights(head, on_mandible, np.linalg.norm(skin - anchors, axis=1))
    K = len(kin_rest)
    _, k_home, k_drive = 0, V, 2 * V + O             # offsets of the blocks in Kin (bone block first)
    tether = np.arange(V)

    def dyn_or_origin(ref):
        """Muscle refs: node j ≥ 0 → dynamic V+j; origin -1-o → kinematic 2V+o."""
        ref = np.asarray(ref)
        return ref >= 0, np.where(ref >= 0, V + ref, 2 * V + (-1 - ref))

    # ---- length springs -----------------------------------------------------------------------
    edges = np.concatenate([skin_edges(head.skin.faces), flap_pairs(head.skin, FLAP_REACH * _size_scale(head))])
    E_e, n_axis, n_cpl = len(edges), len(layer.axis_a), len(layer.couple_a)
    E1 = E_e + n_axis + n_cpl
    rows_e = np.arange(E_e)
    rows_a = E_e + np.arange(n_axis)
    rows_c = E_e + n_axis + np.arange(n_cpl)
    dyn1 = [(rows_e, edges[:, 0], 1.0), (rows_e, edges[:, 1], -1.0),
            (rows_c, V + layer.couple_a, 1.0), (rows_c, V + layer.couple_b, -1.0)]
    kin1 = []
    for end, sign in ((layer.axis_a, 1.0), (layer.axis_b, -1.0)):
        is_dyn, idx = dyn_or_origin(end)
        dyn1.append((rows_a[is_dyn], idx[is_dyn], sign))
        kin1.append((rows_a[~is_dyn], idx[~is_dyn], sign))
    dx1, dk1 = _incidence(E1, N, dyn1), _incidence(E1, K, kin1)
    k1 = np.concatenate([np.full(E_e, params.stiffness("edge_stiffness")),
                         np.full(n_axis + n_cpl, params.stiffness("muscle_axis_stiffness"))])
    rest_dyn = np.concatenate([skin, layer.rest])
    len1 = np.linalg.norm(dx1 @ rest_dyn + dk1 @ kin_rest, axis=1)
    # Shear stiffness of the tissue under each vertex ~ 1/thickness (relative to the head's median, so the
    # same on a scaled head): thin scalp and forehead hold the skin firmly, thick cheeks and lips let it move.
    dist = np.linalg.norm(skin - anchors, axis=1)
    shear = np.clip(np.median(dist) / np.maximum(dist, 1e-6), SHEAR_RANGE[0], SHEAR_RANGE[1])
    # ---- zero-length springs with offsets ------------------------------------------------------
    A = len(layer.att_skin)
    E2 = V + A
    rows_t, rows_s = np.arange(V), V + np.arange(A)
    dyn2 = [(rows_t, tether, 1.0), (rows_s, layer.att_skin, 1.0)]
    kin2 = [(rows_t, k_home + tether, -1.0)]
    for end, coef in ((layer.att_a, 1.0 - layer.att_u), (layer.att_b, layer.att_u)):
        is_dyn, idx = dyn_or_origin(end)
        dyn2.append((rows_s[is_dyn], idx[is_dyn], -coef[is_dyn]))
        kin2.append((rows_s[~is_dyn], idx[~is_dyn], -coef[~is_dyn]))
    dx2, dk2 = _incidence(E2, N, dyn2), _incidence(E2, K, kin2)
    k2 = np.concatenate([params.stiffness("anchor_stiffness") * shear,
                         params.stiffness("attachment_stiffness") * layer.att_w])
    off2 = dx2 @ rest_dyn + dk2 @ kin_rest
    off2_mandible = np.concatenate([np.zeros(V, bool), np.array(
        [head.muscles[k].bone == "mandible" for k in layer.att_muscle], bool).reshape(-1)])
    lap = umbrella_operator(head.skin.faces, V)
    a2 = (dx2.T @ sp.diags(k2) @ dx2).tocsr()
    # ---- masses and the non-penetration constraint ---------------------------------------------
    mass = np.concatenate([np.full(V, params.vertex_mass), np.full(M, params.muscle_node_mass)])
    # Volume springs and non-penetration both work along the skin's own outward normal: sliding over the
    # bone stays free, while the tissue between skin and bone keeps its thickness (springs) and never thins
    # below the skin + muscle layer thickness, or 60 % of a thinner layer (constraint). Where the bone is not
    # behind the skin (mouth and eye cavities) neither applies.
    skin_normal = head.skin.vertex_normals()
    height = np.einsum("ij,ij->i", skin - anchors, skin_normal)
    behind = height > 1e-6
    clearance = np.where(behind & ~alveolar, np.minimum(params.skin_thickness + params.muscle_layer_thickness,
                                                        MIN_DEPTH_KEPT * height), -np.inf)
    return SpringSystem(
        n_skin=V, n_dyn=N, layer=layer, params=params, rest=rest_dyn, mass=mass, kin_rest=kin_rest,
        kin_mandible=kin_mandible, drive_slice=slice(k_drive, k_drive + M), dx1=dx1, dx1_t=dx1.T.tocsr(),
        dk1=dk1, k1=k1, len1=len1, axis_slice=slice(E_e, E_e + n_axis), dx2=dx2, dk2=dk2, k2=k2,
        off2=off2, off2_mandible=off2_mandible, a2=a2,
        lap=lap, lap_t=lap.T.tocsr(), bend_k=params.stiffness("bending_stiffness"), bend_delta=lap @ skin,
        edge_a=np.ascontiguousarray(edges[:, 0]), edge_b=np.ascontiguousarray(edges[:, 1]), normal=skin_normal,
        depth=height, volume_on=behind & ~alveolar, clearance=clearance,
        skin_on_mandible=on_mandible, jaw_hinge=np.asarray(head.jaw_hinge, float),
        home_weight=home_weight, home_slice=slice(k_home, k_home + V),
        node_stiffness=(dx1.T @ sp.diags(k1) @ dx1 + a2).diagonal()[V:])


def bending_targets(system: SpringSystem, jaw: float) -> np.ndarray:
    """(V, 3) rest umbrella vectors δ for a jaw angle, each turned by its vertex's jaw share."""

    return turn_vectors(system.bend_delta, system.jaw_hinge, jaw, system.home_weight)
