"""Dense, topology-keeping correspondence after the feature-mesh refinement: every skin vertex to the scan.

The TPS of the refinement is smooth by construction and cannot follow a scan closely with ~4k vertices moved
by ~1k landmark pairs. This stage moves each skin vertex on its own, towards a conservatively accepted scan
counterpart (closest point or ±normal ray: near, normals agreeing, not at a hole border), and pulls the skin
towards scan samples that no vertex reaches (both directions, as in non-rigid ICP). A sparse regulariser on
the displacement from the TPS result (membrane + bending, graph Laplacian) keeps the skin a smooth surface and
carries vertices without counterparts (the back of the head, holes, the neck cut) smoothly, so nothing
spikes. Stiffness is annealed from stiff to soft. Folds are checked after every solve and self-intersections
after every step (so a crossing is caught where it starts, not only at the end); the stage backs off locally,
first the offending triangles' own vertices only (data terms dropped, stiffened, held to the TPS skin), a ring
wider every second round, and re-solves until there are none.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from workbench.core.fitting import metrics
from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh, barycentric_of, unique_edges

STIFFNESS = (3.0, 1.0, 0.3, 0.1, 0.03, 0.01)  # membrane weight per level (stiff → soft), × the data weight 1
BENDING = 0.3                          # bending (Laplacian²) weight relative to the membrane weight
ITERATIONS = (1, 1, 1, 1, 1, 2)        # correspondence updates per stiffness level (an int: the same for all)
BOUND_MM = (15.0, 12.0, 10.0, 8.0, 8.0, 8.0)  # largest accepted vertex-to-scan distance per level (working mm)
COS_MIN = np.cos(np.radians(45.0))     # skin normal vs. scan normal at an accepted counterpart
PLANE = 0.8                            # share of point-to-plane (sliding allowed) vs. point-to-point pull
SCAN_WEIGHT = 2.0                      # weight of the scan → skin pulls relative to skin → scan
SCAN_SAMPLES = 20000                   # scan samples for the scan → skin direction (not at hole borders)
COS_FOLD = np.cos(np.radians(80.0))    # a triangle turned more than this from the TPS skin is a fold
OCCLUDED_MM = 8.0                      # a vertex facing its own skin this close has no scan counterpart
OCCLUDED_RINGS = 1                     # … nor its neighbours this many edges away
BORDER_RINGS = 0                       # the neck cut (0: its own vertices only) takes no data term
BACKOFF_ROUNDS = 6                     # re-solves per step to undo folds (0, 0, 1, 1, 2, 2 rings)
BACKOFF_RING0 = 0                      # rings beyond a fold's own vertices backed off in the first rounds
NODATA_STIFFNESS = 0.03                # the least stiffness of a vertex without a counterpart of its own
ANCHOR = 1.0                           # first weight holding a backed-off vertex at the TPS skin (×10 a round)
PIN_WEIGHT = 10.0                      # weight of a placed landmark (a vertex's own pull weighs ≤ 1)
QUERY_MARGIN = 1e-3                    # mm: float32 closest points are exact to far less than this
FOLLOW_POINTS = 700                    # skin vertices that steer the TPS carrying the rest of the head
FOLLOW_SMOOTHING = 0.5                 # its λ (mm): the residual is small and goes to the skin alone


@dataclass
class DenseResult:
    vertices: np.ndarray               # (V, 3) fitted skin, same order as the input skin
    start: np.ndarray                  # (V, 3) the skin it started from (the refinement's TPS skin)
    accepted: np.ndarray               # (V,) bool: the vertex had an accepted scan counterpart at the end
    backed_off: np.ndarray             # (V,) bool: vertices whose data terms were dropped to undo a fold
    timings: dict = field(default_factory=dict)
    levels: list = field(default_factory=list)   # per outer step: accepted vertices, scan pulls, median pull


def graph_laplacian(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """Unnormalised graph Laplacian D − A of the mesh edges (symmetric, positive semi-definite)."""
    e = unique_edges(faces)
    a = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    a = (a + a.T).tocsr()
    return (sp.diags(np.asarray(a.sum(1)).ravel()) - a).tocsr()


def regulariser(edges: np.ndarray, n: int, stiff: np.ndarray) -> sp.csr_matrix:
    """Membrane + bending on the displacement: Bᵀ S B + BENDING · Kᵀ S K (B edge incidence, K = BᵀB the graph
    Laplacian, S the per-edge / per-vertex stiffness multipliers raised where a fold was undone)."""
    return _Regulariser(edges, n)(stiff)


class _Regulariser:
    """:func:`regulariser` for one topology and many stiffnesses (B and K built once)."""

    def __init__(self, edges: np.ndarray, n: int):
        m = len(edges)
        self.edges = edges
        self.b = sp.csr_matrix((np.r_[np.ones(m), -np.ones(m)], (np.r_[np.arange(m), np.arange(m)],
                                                                  edges.T.ravel())), shape=(m, n))
        self.bt = self.b.T.tocsr()
        self.k = (self.bt @ self.b).tocsr()            # symmetric: Kᵀ = K

    def __call__(self, stiff: np.ndarray) -> sp.csr_matrix:
        s_edge = np.maximum(stiff[self.edges[:, 0]], stiff[self.edges[:, 1]])
        return (self.bt @ sp.diags(s_edge) @ self.b + BENDING * (self.k @ sp.diags(stiff) @ self.k)).tocsr()


def _rings(faces: np.ndarray, seed: np.ndarray, rings: int, n: int) -> np.ndarray:
    """Vertices within ``rings`` edges of the ``seed`` mask (sparse adjacency products)."""
    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj = adj + adj.T
    out = seed.astype(float)
    for _ in range(rings):
        out = out + adj @ out
    return out > 0


def border_vertices(faces: np.ndarray, n: int) -> np.ndarray:
    """(n,) True on the skin's open border (the neck cut)."""
    e = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, cnt = np.unique(e, axis=0, return_counts=True)
    mask = np.zeros(n, bool)
    mask[uniq[cnt == 1].ravel()] = True
    return mask


def counterparts(points: np.ndarray, normals: np.ndarray, scan: Surface, bound: float, cos_min: float = COS_MIN):
    """Per skin vertex: the nearest acceptable scan point among the closest point and the ±normal ray hits.

    Acceptable: within ``bound``, scan normal within the angle of the vertex normal, not on a hole-border
    face. Returns (target (N, 3), scan normal (N, 3), distance (N,), accepted (N,)).
    """
    return _counterparts(points, normals, scan, bound, cos_min)[:4]


def _counterparts(points, normals, scan: Surface, bound: float, cos_min: float = COS_MIN):
    """:func:`counterparts`, plus each point's distance to the scan (N,)."""
    pos, face, dist = scan.closest(points)
    t, rface = scan.cast_both(points, normals)
    cands = [(pos, face, dist)]
    for k in range(2):
        ok = rface[:, k] >= 0
        tt = np.where(ok, t[:, k], np.inf)
        cands.append((points + np.nan_to_num(tt, posinf=0.0)[:, None] * normals, np.where(ok, rface[:, k], 0),
                      np.abs(tt)))
    best = np.full(len(points), np.inf)
    target, tnormal = points.copy(), normals.copy()
    for p, f, d in cands:
        good = (d <= bound) & ((scan.normals[f] * normals).sum(1) >= cos_min) & ~scan.border[f]
        better = good & (d < best)
        best = np.where(better, d, best)
        target = np.where(better[:, None], p, target)
        tnormal = np.where(better[:, None], scan.normals[f], tnormal)
    accepted = np.isfinite(best)
    return target, tnormal, np.where(accepted, best, np.nan), accepted, dist


def occluded(skin: Mesh, reach: float = OCCLUDED_MM) -> np.ndarray:
    """(V,) True where the skin's own outward ray meets the skin again within ``reach``: the mouth slit, eyelid
    and ear creases, nostril rims. A scan cannot see there, and pulling them makes the lips pass through each other."""
    nrm = skin.vertex_normals()
    t, _ = Surface(skin).cast(skin.vertices + 0.05 * nrm, nrm)
    return t < reach


def _pull(current: np.ndarray, target: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Where ``current`` should go: mostly onto the target's tangent plane (sliding free), partly onto it."""
    plane = current + ((target - current) * normal).sum(1, keepdims=True) * normal
    return PLANE * plane + (1 - PLANE) * target


def _robust(dist: np.ndarray, bound: float) -> np.ndarray:
    """Down-weight far counterparts (Geman–McClure at a third of the bound): doubtful pulls count less."""
    s = bound / 3.0
    return 1.0 / (1.0 + (dist / s) ** 2)


def _scan_pulls(skin: Mesh, samples: np.ndarray, snormals: np.ndarray, bound: float, skin_border: np.ndarray):
    """Scan samples → their closest skin points (rows of barycentric weights), where acceptable.

    Returns (B sparse (m, V), targets (m, 3), weights (m,), skin triangle (m, 3)) for the accepted samples, and
    every sample's distance to the skin.
    """
    surf = Surface(skin)
    pos, face, dist = surf.closest(samples)
    good = (dist <= bound) & ((surf.normals[face] * snormals).sum(1) >= COS_MIN)
    tri = skin.faces[face]
    good &= ~skin_border[tri].any(1)                      # the neck cut: scan below it has no counterpart
    tri, pos, face = tri[good], pos[good], face[good]
    bary = barycentric_of(skin.vertices[tri], pos)
    m = len(tri)
    b = sp.csr_matrix((bary.ravel(), (np.repeat(np.arange(m), 3), tri.ravel())), shape=(m, skin.n_vertices))
    target = _pull(pos, samples[good], snormals[good])
    return b, target, _robust(dist[good], bound), tri, dist


def _solve(reg: sp.csr_matrix, w: np.ndarray, rhs_v: np.ndarray, b: sp.csr_matrix, wb: np.ndarray,
           rhs_b: np.ndarray, x0: np.ndarray, order: dict | None = None) -> np.ndarray:
    """argmin_X  ‖X − X0‖²_reg + Σ w ‖X − t‖² + Σ wb ‖B X − tb‖² (three coordinates, one LU).

    ``order``: a dict that keeps the fill-reducing ordering of the first factorisation for the next ones (the
    sparsity of every system of one skin lies within the regulariser's, so one ordering serves them all).
    """
    # tiny diagonal: solvable even with no data; it pulls towards X0 (towards the origin, it moved a skin without
    # any data term by minus its mean: the regulariser does not see a translation)
    a = reg + sp.diags(w + 1e-9) + (b.T @ sp.diags(wb) @ b)
    rhs = reg @ x0 + w[:, None] * rhs_v + 1e-9 * x0 + b.T @ (wb[:, None] * rhs_b)
    # symmetric positive definite: a symmetric ordering factorises 3-7× faster than the default
    if order is None or "perm" not in order:
        lu = splu(sp.csc_matrix(a), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
        if order is not None:
            order["perm"] = np.argsort(lu.perm_c)
        return lu.solve(rhs)
    p = order["perm"]                                  # the same ordering again, applied beforehand
    lu = splu(sp.csc_matrix(a[p][:, p]), permc_spec="NATURAL", options={"SymmetricMode": True})
    out = np.empty_like(rhs)
    out[p] = lu.solve(rhs[p])
    return out


def _folds(x0_normals: np.ndarray, ref_normals: np.ndarray, faces: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(F,) faces turned more than the fold angle away from the TPS skin, or over (> 90°) against the reference,
    or with a vertex that is not finite."""
    nrm = Mesh(x, faces).face_normals()
    bad = ((x0_normals * nrm).sum(1) < COS_FOLD) | ((ref_normals * nrm).sum(1) < 0)
    return bad | ~np.isfinite(x[faces]).all((1, 2))     # a failed solve is no pass


def dense_fit(skin: Mesh, scan: Surface, *, reference: Mesh | None = None, samples: tuple | None = None,
              keep: np.ndarray | None = None, pins: tuple | None = None, stiffness=None, bounds=None,
              iterations: int | None = None) -> DenseResult:
    """Move each vertex of ``skin`` (the TPS-fitted reference skin, working frame) onto ``scan``.

    ``reference``: the undeformed reference skin (no triangle may turn over against it).
    ``samples``: (points, normals) on the scan for the scan → skin direction (drawn here if None).
    ``keep``: (V,) True for vertices that must not take data terms (beyond the neck cut, which is automatic).
    ``pins``: (SurfacePoints on the skin, targets (P, 3)) held there with weight ``PIN_WEIGHT`` (the landmarks
    the analyst placed: the dense pulls must not slide them along the surface).
    ``stiffness``, ``bounds``, ``iterations``: per level (default STIFFNESS, BOUND_MM, ITERATIONS).
    Vertex count, order and triangles are kept; the result has no fold or new self-intersection relative to
    ``skin``: where a step would make one, the neighbourhood loses its data terms and is stiffened ×10, and the
    step is solved again (the regulariser then carries it smoothly with its surroundings). See :class:`DenseFit`.
    """
    fit = DenseFit(skin, scan, reference=reference, samples=samples, keep=keep, pins=pins)
    return fit.run(STIFFNESS if stiffness is None else stiffness, BOUND_MM if bounds is None else bounds,
                   ITERATIONS if iterations is None else iterations)


@dataclass
class Correspondence:
    """Counterparts both ways at one skin shape, for one step's solve and its back-off re-solves."""

    ok: np.ndarray                     # (V,) bool: the vertex has an accepted scan counterpart
    w: np.ndarray                      # (V,) its robust weight (0 without one)
    pull: np.ndarray                   # (V, 3) mm: where the vertex is pulled (its start where none)
    dist: np.ndarray                   # (V,) mm to the counterpart (NaN where none)
    b: sp.csr_matrix                   # (m, V) barycentric rows of the accepted scan → skin pulls
    tb: np.ndarray                     # (m, 3) mm: their targets
    wb: np.ndarray                     # (m,) their robust weights
    tri: np.ndarray                    # (m, 3) the skin triangle each pull acts on
    bound: float                       # mm: the step's largest accepted distance


class DenseFit:
    """The dense stage on one skin and one scan (:func:`dense_fit`): set up here, then :meth:`run` anneals the
    stiffness level by level; each step finds counterparts (:meth:`correspond`), solves (:meth:`solve`) and backs
    off around folds and crossings (:meth:`bad_faces`, :meth:`back_off`); :meth:`finish` makes the result
    fold-free. The skin's state (positions, backed-off vertices, stiffness and anchor multipliers) lives here.
    """

    def __init__(self, skin: Mesh, scan: Surface, *, reference: Mesh | None = None, samples: tuple | None = None,
                 keep: np.ndarray | None = None, pins: tuple | None = None):
        self.t0 = time.perf_counter()
        self.scan = scan
        self.n, self.faces = n, faces = skin.n_vertices, skin.faces
        self.x0 = skin.vertices.copy()
        self.x0_normals = skin.face_normals()
        ref_normals = self.x0_normals if reference is None else reference.face_normals()
        # a triangle already over in the start cannot be undone here: only its turning from the start counts
        self.ref_normals = np.where(((ref_normals * self.x0_normals).sum(1) < 0)[:, None], self.x0_normals,
                                    ref_normals)
        self.edges = unique_edges(faces)
        self.no_data = _rings(faces, border_vertices(faces, n), BORDER_RINGS, n)
        self.no_data |= _rings(faces, occluded(skin), OCCLUDED_RINGS, n)
        if keep is not None:
            self.no_data |= keep
        if samples is None:
            pts, f = scan.sample(SCAN_SAMPLES, seed=3, mask=~scan.border)
            samples = (pts, scan.normals[f])
        self.samples = samples
        self.base_self = metrics.self_intersecting_faces(skin, self.edges)
        self.x = self.x0.copy()
        self.off = np.zeros(n, bool)              # backed off: no data terms, held at the TPS skin
        self.stiff = np.ones(n)                   # per-vertex stiffness multiplier (×10 per back-off)
        self.anchor = np.zeros(n)                 # weight holding a backed-off vertex at the TPS skin
        self.accepted = np.zeros(n, bool)         # the last solve's vertices with a counterpart
        self.levels: list = []
        self.timings = {"correspond_s": 0.0, "solve_s": 0.0, "check_s": 0.0}
        self.make_reg = _Regulariser(self.edges, n)
        self.reg_key: bytes | None = None         # the stiffness the cached regulariser was built for
        self.reg: sp.csr_matrix | None = None
        self.order: dict = {}                     # one fill-reducing ordering for every solve
        if pins is not None and len(pins[1]):
            tri = faces[pins[0].triangles]
            m = len(tri)
            self.pin_b = sp.csr_matrix((pins[0].barycentric.ravel(), (np.repeat(np.arange(m), 3), tri.ravel())),
                                       shape=(m, n))
            self.pin_t, self.pin_w = np.asarray(pins[1], float), np.full(m, PIN_WEIGHT)
        else:
            self.pin_b, self.pin_t, self.pin_w = sp.csr_matrix((0, n)), np.zeros((0, 3)), np.zeros(0)
        # Lower bounds of the distances between skin vertices and the scan, and between scan samples and the
        # skin: a point of the skin moves no farther than its vertices, so a distance shrinks by at most that
        # motion. What is certainly beyond a step's bound (shoulders, hair, the back of the head of a face scan)
        # is not queried.
        self.low_v = np.zeros(n)                  # per vertex, a distance to the scan it is not closer than …
        self.low_v_at = self.x0.copy()            # … measured at these positions
        self.low_s = np.zeros(len(samples[0]))    # per scan sample, the same towards the skin …
        self.low_s_at = np.zeros(len(samples[0]))  # … at this much skin motion so far
        self.moved = 0.0                          # mm: the most any vertex moved, summed over the queries
        self.last_x = self.x0.copy()              # the skin of the last query

    def run(self, stiffness, bounds, iterations) -> DenseResult:
        """Every level (stiff → soft), each ``iterations`` steps, then :meth:`finish`."""
        per_level = list(iterations) if np.ndim(iterations) else [int(iterations)] * len(stiffness)
        for alpha, bound, count in zip(stiffness, bounds, per_level):
            for _ in range(count):
                self.step(alpha, bound)
        return self.finish()

    def step(self, alpha: float, bound: float) -> None:
        """Counterparts, one solve, and re-solves that back off around folds and crossings."""
        c = self.correspond(bound, self.x)
        new = self.solve(alpha, c)
        # undo folds and crossings before going softer: a fold that comes back takes a wider neighbourhood;
        # crossings are looked for after the first solve of a step, and again while they persist
        crossed = True
        for round_ in range(BACKOFF_ROUNDS):
            bad, crossed = self.bad_faces(new, crossed)
            if not bad.any():
                break
            self.back_off(bad, BACKOFF_RING0 + round_ // 2)
            new = self.solve(alpha, c)
        self.x = new

    def regulariser(self, stiff: np.ndarray) -> sp.csr_matrix:
        """The regulariser for ``stiff``, rebuilt only after a back-off changed the stiffness."""
        key = stiff.tobytes()
        if self.reg_key != key:
            self.reg_key, self.reg = key, self.make_reg(stiff)
        return self.reg

    def correspond(self, bound: float, x: np.ndarray) -> Correspondence:
        """Counterparts both ways at skin ``x`` (V, 3) (reused by back-off re-solves of the same step)."""
        ta = time.perf_counter()
        n = self.n
        cur = Mesh(x, self.faces)
        nrm = cur.vertex_normals()
        ask = (self.low_v - np.linalg.norm(x - self.low_v_at, axis=1) <= bound + QUERY_MARGIN) & ~self.no_data
        target, tn, dist, ok = x.copy(), nrm.copy(), np.full(n, np.nan), np.zeros(n, bool)
        target[ask], tn[ask], dist[ask], ok[ask], self.low_v[ask] = _counterparts(x[ask], nrm[ask], self.scan,
                                                                                  bound)
        self.low_v_at[ask] = x[ask]
        self.moved += float(np.linalg.norm(x - self.last_x, axis=1).max())
        self.last_x = x.copy()
        ask = self.low_s - (self.moved - self.low_s_at) <= bound + QUERY_MARGIN
        b, tb, wb, tri, self.low_s[ask] = _scan_pulls(cur, self.samples[0][ask], self.samples[1][ask], bound,
                                                      self.no_data)
        self.low_s_at[ask] = self.moved
        self.timings["correspond_s"] += time.perf_counter() - ta
        return Correspondence(ok=ok, w=np.where(ok, _robust(np.nan_to_num(dist), bound), 0.0),
                              pull=np.where(ok[:, None], _pull(x, target, tn), self.x0), dist=dist,
                              b=b, tb=tb, wb=wb, tri=tri, bound=bound)

    def solve(self, alpha: float, c: Correspondence) -> np.ndarray:
        """The skin (V, 3) mm at membrane weight ``alpha`` with the data terms of ``c`` (less backed-off ones)."""
        tb_ = time.perf_counter()
        ok = c.ok & ~self.off
        w = np.where(ok, c.w, 0.0)
        w_all = w + self.anchor                        # backed-off vertices are held at the TPS skin
        rhs_v = (w[:, None] * c.pull + self.anchor[:, None] * self.x0) / np.maximum(w_all, 1e-12)[:, None]
        rows = ~self.off[c.tri].any(1)
        # the softest levels are for the skin the scan sees: a vertex without a counterpart of its own stays stiffer
        s_eff = self.stiff * np.where(ok, 1.0, NODATA_STIFFNESS / alpha) if NODATA_STIFFNESS > alpha else self.stiff
        new = _solve(alpha * self.regulariser(s_eff), w_all, rhs_v, sp.vstack([c.b[rows], self.pin_b]).tocsr(),
                     np.r_[SCAN_WEIGHT * c.wb[rows], self.pin_w], np.vstack([c.tb[rows], self.pin_t]), self.x0,
                     self.order)
        self.timings["solve_s"] += time.perf_counter() - tb_
        self.accepted[:] = ok
        self.levels.append({"stiffness": alpha, "bound_mm": c.bound, "vertices": int(ok.sum()),
                            "scan_pulls": int(rows.sum()), "backed_off": int(self.off.sum()),
                            "median_pull_mm": float(np.nanmedian(c.dist[ok])) if ok.any() else float("nan")})
        return new

    def bad_faces(self, x: np.ndarray, self_check: bool) -> tuple[np.ndarray, bool]:
        """Folded faces (F,) of skin ``x`` (and, with ``self_check``, faces newly crossing another); whether any
        crossed."""
        tc = time.perf_counter()
        bad = _folds(self.x0_normals, self.ref_normals, self.faces, x)
        crossed = False
        if self_check:
            cross = np.setdiff1d(metrics.self_intersecting_faces(Mesh(x, self.faces), self.edges), self.base_self)
            bad[cross] = True
            crossed = len(cross) > 0
        self.timings["check_s"] += time.perf_counter() - tc
        return bad, crossed

    def back_off(self, bad: np.ndarray, rings: int) -> None:
        """The vertices of the ``bad`` faces and ``rings`` edges around: data terms dropped, stiffened ×10, held
        at the TPS skin ×10 harder."""
        near = _rings(self.faces, np.isin(np.arange(self.n), self.faces[bad].ravel()), rings, self.n)
        self.off[near] = True
        self.stiff[near] *= 10.0
        self.anchor[near] = np.maximum(self.anchor[near] * 10.0, ANCHOR)

    def finish(self) -> DenseResult:
        """Still folded: blend back to the fold-free TPS skin around it, over three rings; as a last resort, the
        stage is dropped rather than a folded skin returned."""
        x, off, faces, n = self.x, self.off, self.faces, self.n
        bad = self.bad_faces(x, True)[0]
        if bad.any():
            seed = np.isin(np.arange(n), faces[bad].ravel())
            hold = np.asarray(sum(_rings(faces, seed, r, n).astype(float) for r in (1, 2, 3))) / 3.0   # 1, 2/3, 1/3
            x = self.x0 + (1.0 - hold)[:, None] * (x - self.x0)
            off |= hold > 0
            if self.bad_faces(x, True)[0].any():
                x, off[:] = self.x0.copy(), True
                self.accepted[:] = False
        self.x = x
        self.timings["total_s"] = time.perf_counter() - self.t0
        return DenseResult(x, self.x0, self.accepted & ~off, off, self.timings, self.levels)


def follow_warp(ref_skin: Mesh, fitted: np.ndarray, landmarks_ref: np.ndarray, landmarks_fit: np.ndarray,
                count: int = FOLLOW_POINTS, smoothing: float = FOLLOW_SMOOTHING):
    """A TPS reference → fitted skin through ~``count`` well-spread skin vertices and the skin landmarks.

    It carries skull, mandible, eyes and muscles along with the dense skin (the skin itself takes the exact
    dense positions); through the landmarks, the skin–skull relation at the paired landmarks is kept (§6 step 6).
    """
    from workbench.core.geometry.warp import ThinPlateSpline

    v = ref_skin.vertices
    cell = float(np.cbrt(np.prod(np.ptp(v, axis=0)) / count))     # one vertex per occupied voxel
    key = np.floor((v - v.min(0)) / cell).astype(np.int64)
    _, pick = np.unique(key, axis=0, return_index=True)
    _, first = np.unique(np.round(v[pick], 3), axis=0, return_index=True)   # seams: coincident vertices
    pick = pick[first]
    from scipy.spatial import cKDTree

    pick = pick[cKDTree(landmarks_ref).query(v[pick])[0] > 0.5]          # a landmark there already steers
    _, first = np.unique(np.round(landmarks_ref, 3), axis=0, return_index=True)
    landmarks_ref, landmarks_fit = landmarks_ref[np.sort(first)], landmarks_fit[np.sort(first)]
    src = np.vstack([v[pick], landmarks_ref])
    dst = np.vstack([fitted[pick], landmarks_fit])
    return ThinPlateSpline(src, dst, smoothing=smoothing)
