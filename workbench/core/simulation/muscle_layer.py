"""The muscle layer as simulation nodes: piecewise-linear fibres, their contracted shapes, skin attachments.

Each muscle's fibre grid (``Muscle.fibres``) becomes dynamic nodes. A contraction moves every node's *drive
target*: along its own fibre polyline towards the bone origin for linear muscles, towards a (movable) centre
for sphincters; the node follows through a drive spring, so skin and merged muscles can resist it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.core.errors import InputError

N_LEVELS = 65          # samples of the shortening fraction for the linear-muscle target table
MAX_FRACTION = 0.95    # a fibre never shortens to nothing
MAX_ACTIVATION = 1.5   # contraction × the largest offered strength scale
TONE = 0.01            # drive stiffness of a relaxed muscle, as a fraction of the full one (passive)


@dataclass
class MuscleLayer:
    names: list                      # muscle names in head order
    kinds: list                      # "linear" | "sphincter"
    rest: np.ndarray                 # (M, 3) rest node positions (all fibre grid nodes, muscle after muscle)
    node_muscle: np.ndarray          # (M,) muscle index of each node
    node_mandible: np.ndarray        # (M,) node rides on the mandible (rotates with the jaw)
    origins: np.ndarray              # (O, 3) bone origins of linear fibres (kinematic)
    origin_muscle: np.ndarray        # (O,)
    centres: np.ndarray              # (S, 3) sphincter centres at rest (kinematic)
    centre_muscle: np.ndarray        # (S,)
    centre_dir: np.ndarray           # (S, 3) unit line along which a movable centre travels
    centre_span: np.ndarray          # (S, 2) travel (mm) at shift -1 and +1; 0 for fixed centres
    # Linear muscles: table of target positions per shortening level (N_LEVELS, M_lin, 3) for their nodes.
    lin_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    lin_table: np.ndarray = field(default_factory=lambda: np.zeros((N_LEVELS, 0, 3)))
    sph_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    sph_centre: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))   # index into centres
    # Springs along each middle axis: (a, b) node refs, ref < 0 means origin -1-ref; rest length; muscle.
    axis_a: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    axis_b: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    axis_len: np.ndarray = field(default_factory=lambda: np.zeros(0))
    axis_muscle: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    couple_a: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))    # merged-muscle couplings
    couple_b: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    # Skin attachments: skin vertex, fibre segment ends (node refs as above), blend u, weight, muscle.
    att_skin: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    att_a: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    att_b: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    att_u: np.ndarray = field(default_factory=lambda: np.zeros(0))
    att_w: np.ndarray = field(default_factory=lambda: np.zeros(0))
    att_muscle: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def n_nodes(self) -> int:
        return len(self.rest)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(f"unknown muscle {name!r}; this head's muscles are: {', '.join(self.names)}.") \
                from None

    def targets(self, fraction: np.ndarray, shift: np.ndarray, activation: np.ndarray) -> np.ndarray:
        """Drive targets (M, 3) in the rest frame for per-muscle shortening ``fraction``, centre ``shift`` and
        ``activation`` (the contraction, ≤ 1 here).

        Linear: along the fibre towards the origin. Sphincter: each node moves the fraction of the way to the
        centre, and the whole ring goes along with the centre's own move (activation × shift × travel), so
        a contracting ring with its centre shifted forward purses and protrudes the lips.
        """
        out = self.rest.copy()
        if len(self.lin_nodes):
            f = np.clip(fraction[self.node_muscle[self.lin_nodes]], 0.0, MAX_FRACTION) * (N_LEVELS - 1) \
                / MAX_FRACTION
            lo = np.minimum(f.astype(np.int64), N_LEVELS - 2)
            t = (f - lo)[:, None]
            cols = np.arange(len(self.lin_nodes))
            out[self.lin_nodes] = (1 - t) * self.lin_table[lo, cols] + t * self.lin_table[lo + 1, cols]
        if len(self.sph_nodes):
            m = self.node_muscle[self.sph_nodes]
            c = self.sph_centre
            sh = shift[m]
            travel = np.where(sh >= 0, sh * self.centre_span[c, 1], -sh * self.centre_span[c, 0])
            move = (np.clip(activation[m], 0.0, 1.0) * travel)[:, None] * self.centre_dir[c]
            f = np.clip(fraction[m], 0.0, MAX_FRACTION)[:, None]
            p = self.rest[self.sph_nodes]
            out[self.sph_nodes] = p + f * (self.centres[c] - p) + move
        return out


def _check(muscle, n_skin: int):
    where = f"muscle {muscle.name!r}"
    hint = "rebuild the head's muscles (workbench.core.model.muscles.rebuild_muscles) or re-create the head."
    if muscle.kind not in ("linear", "sphincter"):
        raise InputError(f"{where} has kind {muscle.kind!r}; only 'linear' and 'sphincter' can be simulated.")
    if muscle.bone not in ("skull", "mandible"):
        raise InputError(f"{where} is attached to {muscle.bone!r}; it must be 'skull' or 'mandible'.")
    fib = np.asarray(muscle.fibres, dtype=float)
    if fib.ndim != 3 or fib.shape != (muscle.rows, muscle.cols, 3) or muscle.rows < 2 or muscle.cols < 1:
        raise InputError(f"{where} has fibres of shape {fib.shape}, expected ({muscle.rows}, {muscle.cols}, 3) "
                         f"with at least 2 rows; {hint}")
    if not np.isfinite(fib).all():
        raise InputError(f"{where} has NaN fibre points; {hint}")
    if muscle.kind == "linear":
        org = np.asarray(muscle.origin, dtype=float)
        if org.shape != (muscle.cols, 3) or not np.isfinite(org).all():
            raise InputError(f"{where} has origins of shape {org.shape}, expected ({muscle.cols}, 3); {hint}")
    elif np.asarray(muscle.centre).shape != (3,) or not np.isfinite(muscle.centre).all():
        raise InputError(f"{where} is a sphincter without a valid centre; {hint}")
    ins = np.asarray(muscle.insertion)
    w = np.asarray(muscle.insertion_weights, dtype=float)
    if len(ins) == 0:
        raise InputError(f"{where} has no skin insertion vertices, so it cannot move the skin; {hint}")
    if len(w) != len(ins):
        raise InputError(f"{where} has {len(ins)} insertion vertices but {len(w)} weights; {hint}")
    if ins.min() < 0 or ins.max() >= n_skin:
        raise InputError(f"{where} inserts into skin vertex {int(ins.max())} but the skin has {n_skin} "
                         f"vertices; the muscle data belongs to another mesh. {hint}")
    if not np.isfinite(w).all() or (w < 0).any():
        raise InputError(f"{where} has negative or NaN insertion weights; {hint}")


def _closest_on_segments(points, a, b):
    """For each point, the closest of the segments a→b: (segment index, parameter u)."""
    ab = b - a                                                             # (S, 3)
    den = np.maximum((ab * ab).sum(1), 1e-12)
    u = np.clip(((points[:, None] - a[None]) * ab[None]).sum(2) / den[None], 0.0, 1.0)   # (P, S)
    proj = a[None] + u[..., None] * ab[None]
    d2 = ((points[:, None] - proj) ** 2).sum(2)
    seg = d2.argmin(1)
    return seg, u[np.arange(len(points)), seg]


def build_muscle_layer(muscles, skin_vertices: np.ndarray, params, size_scale: float = 1.0) -> MuscleLayer:
    """Turn the head's Muscle records into simulation nodes, fibre tables, axis springs and attachments.

    ``size_scale`` (the head's breadth over the reference's) scales the lip centres' travel in mm.
    """
    if not muscles:
        raise InputError("the head has no muscles, so it cannot be animated; use a head derived from the "
                         "reference head (its muscles are rebuilt by every deformation).")
    names = [m.name for m in muscles]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"muscle names repeat ({', '.join(dup)}); each muscle needs its own name.")
    for m in muscles:
        _check(m, len(skin_vertices))
        for other in m.merged_with:
            if other not in names:
                raise InputError(f"muscle {m.name!r} is merged with {other!r}, which the head does not have.")
    rest, node_m, node_jaw, lin_nodes, lin_tab, sph_nodes, sph_c = [], [], [], [], [], [], []
    origins, origin_m, centres, centre_m, centre_dir, centre_span = [], [], [], [], [], []
    axis = []            # (a, b, length, muscle)
    mid_nodes = {}       # muscle name -> node refs of its middle axis
    att = []             # (skin, a, b, u, w, muscle)
    levels = np.linspace(0.0, MAX_FRACTION, N_LEVELS)
    offset = 0
    for k, m in enumerate(muscles):
        fib = np.asarray(m.fibres, dtype=float)
        rows, cols = m.rows, m.cols
        ids = offset + np.arange(rows * cols).reshape(rows, cols)
        rest.append(fib.reshape(-1, 3))
        node_m.append(np.full(rows * cols, k))
        node_jaw.append(np.full(rows * cols, m.bone == "mandible"))
        if m.kind == "linear":
            o0 = len(origins)
            origins.extend(np.asarray(m.origin, dtype=float))
            origin_m.extend([k] * cols)
            orefs = -1 - (o0 + np.arange(cols))                         # origin refs (kinematic)
            poly = np.concatenate([np.asarray(m.origin, float)[None], fib], axis=0)   # (rows+1, cols, 3)
            seg = np.linalg.norm(np.diff(poly, axis=0), axis=2)                        # (rows, cols)
            s = np.concatenate([np.zeros((1, cols)), np.cumsum(seg, axis=0)], axis=0)  # arc length
            # Target of node (r, c) at shortening f: the point at arc length s(1-f) on its rest polyline.
            tab = np.empty((N_LEVELS, rows, cols, 3))
            for c in range(cols):
                for d in range(3):
                    tab[:, :, c, d] = np.interp(s[1:, c][None] * (1 - levels[:, None]), s[:, c], poly[:, c, d])
            lin_nodes.append(ids.reshape(-1))
            lin_tab.append(tab.reshape(N_LEVELS, -1, 3))
            mid = cols // 2
            chain = np.concatenate([[orefs[mid]], ids[:, mid]])
            segs_a = np.concatenate([orefs[None], ids[:-1]], axis=0)     # along every fibre
            segs_b = ids
        else:
            centre = np.asarray(m.centre, dtype=float)
            centres.append(centre)
            centre_m.append(k)
            extra = m.extra if isinstance(m.extra, dict) else {}
            direction = np.asarray(extra.get("centre_direction", [0.0, 0.0, 1.0]), dtype=float).reshape(3)
            direction = direction / max(np.linalg.norm(direction), 1e-12)
            lo, hi = (float(v) for v in extra.get("centre_line_mm", (0.0, 0.0)))   # travel at shift -1 / +1
            centre_dir.append(direction)
            centre_span.append((lo * size_scale, hi * size_scale))
            sph_nodes.append(ids.reshape(-1))
            sph_c.append(np.full(rows * cols, len(centres) - 1))
            chain = ids[rows // 2]
            segs_a, segs_b = ids[:, :-1], ids[:, 1:]                      # around every ring
            if cols < 2:
                segs_a, segs_b = ids[:-1], ids[1:]
        mid_nodes[m.name] = chain
        for a, b in zip(chain[:-1], chain[1:]):
            axis.append((a, b, k))
        # Skin attachments: each insertion vertex to the closest point of the muscle's fibre segments.
        all_pos = np.concatenate(rest)
        org = np.asarray(origins, float).reshape(-1, 3)

        def pos(ref):
            ref = np.asarray(ref).reshape(-1)
            return np.where((ref >= 0)[:, None], all_pos[np.maximum(ref, 0)], org[np.maximum(-1 - ref, 0)]
                            if len(org) else 0.0)

        sa, sb = np.asarray(segs_a).reshape(-1), np.asarray(segs_b).reshape(-1)
        ins = np.asarray(m.insertion, dtype=np.int64)
        seg, u = _closest_on_segments(skin_vertices[ins], pos(sa), pos(sb))
        for i, s_, uu, w in zip(ins, seg, u, np.asarray(m.insertion_weights, float)):
            att.append((i, sa[s_], sb[s_], uu, w, k))
        offset += rows * cols
    layer = MuscleLayer(
        names=names, kinds=[m.kind for m in muscles], rest=np.concatenate(rest),
        node_muscle=np.concatenate(node_m), node_mandible=np.concatenate(node_jaw),
        origins=np.asarray(origins, float).reshape(-1, 3), origin_muscle=np.asarray(origin_m, np.int64),
        centres=np.asarray(centres, float).reshape(-1, 3), centre_muscle=np.asarray(centre_m, np.int64),
        centre_dir=np.asarray(centre_dir, float).reshape(-1, 3),
        centre_span=np.asarray(centre_span, float).reshape(-1, 2))
    if lin_nodes:
        layer.lin_nodes = np.concatenate(lin_nodes)
        layer.lin_table = np.concatenate(lin_tab, axis=1)
    if sph_nodes:
        layer.sph_nodes = np.concatenate(sph_nodes)
        layer.sph_centre = np.concatenate(sph_c)
    ref_pos = lambda r: layer.rest[r] if r >= 0 else layer.origins[-1 - r]     # noqa: E731
    if axis:
        layer.axis_a, layer.axis_b, layer.axis_muscle = (np.array(x, np.int64) for x in zip(*axis))
        layer.axis_len = np.array([np.linalg.norm(ref_pos(a) - ref_pos(b)) for a, b, _ in axis])
    pairs = sorted({tuple(sorted((names.index(m.name), names.index(o)))) for m in muscles for o in m.merged_with})
    ca, cb = [], []
    for i, j in pairs:         # the common node: the closest pair of middle-axis nodes of the merged muscles
        a = np.array([r for r in mid_nodes[names[i]] if r >= 0])
        b = np.array([r for r in mid_nodes[names[j]] if r >= 0])
        d = np.linalg.norm(layer.rest[a][:, None] - layer.rest[b][None], axis=2)
        ia, ib = np.unravel_index(d.argmin(), d.shape)
        ca.append(a[ia]); cb.append(b[ib])
    layer.couple_a, layer.couple_b = np.array(ca, np.int64), np.array(cb, np.int64)
    (layer.att_skin, layer.att_a, layer.att_b, layer.att_u, layer.att_w, layer.att_muscle) = (
        np.array(x) for x in zip(*att))
    layer.att_skin = layer.att_skin.astype(np.int64)
    layer.att_a = layer.att_a.astype(np.int64)
    layer.att_b = layer.att_b.astype(np.int64)
    layer.att_muscle = layer.att_muscle.astype(np.int64)
    return layer
