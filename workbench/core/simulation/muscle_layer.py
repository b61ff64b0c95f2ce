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


def build_muscle_layer(muscles, skin_vertices: np.ndarray, *, size_scale: float = 1.0) -> MuscleLayer:
    """Turn the head's Muscle records into simulation nodes, fibre tables, axis springs and attachments.

    ``skin_vertices`` (V, 3) mm; ``size_scale`` (the head's breadth over the reference's) scales the lip centres'
    travel in mm. See :class:`MuscleLayerBuilder`.
    """
    return MuscleLayerBuilder(muscles, skin_vertices, size_scale=size_scale).build()


class MuscleLayerBuilder:
    """:func:`build_muscle_layer` in stages: the muscles checked in ``__init__``; :meth:`build` adds each muscle's
    nodes (:meth:`add_linear` / :meth:`add_sphincter`: fibre tables or centres, the middle axis) and skin
    attachments (:meth:`attach`), then assembles the layer with its axis springs and merged-muscle couplings.
    The per-muscle pieces gather in the attributes until :meth:`build` joins them.
    """

    def __init__(self, muscles, skin_vertices: np.ndarray, *, size_scale: float = 1.0):
        if not muscles:
            raise InputError("the head has no muscles, so it cannot be animated; use a head derived from the "
                             "reference head (its muscles are rebuilt by every deformation).")
        self.muscles = list(muscles)
        self.names = [m.name for m in self.muscles]
        if len(set(self.names)) != len(self.names):
            dup = sorted({n for n in self.names if self.names.count(n) > 1})
            raise InputError(f"muscle names repeat ({', '.join(dup)}); each muscle needs its own name.")
        for m in self.muscles:
            _check(m, len(skin_vertices))
            for other in m.merged_with:
                if other not in self.names:
                    raise InputError(f"muscle {m.name!r} is merged with {other!r}, which the head does not have.")
        self.skin_vertices = skin_vertices
        self.size_scale = size_scale
        self.levels = np.linspace(0.0, MAX_FRACTION, N_LEVELS)   # shortening fractions of the target tables
        self.rest: list[np.ndarray] = []           # per muscle: its nodes' rest positions (rows*cols, 3)
        self.node_muscle: list[np.ndarray] = []
        self.node_mandible: list[np.ndarray] = []
        self.lin_nodes: list[np.ndarray] = []
        self.lin_table: list[np.ndarray] = []
        self.sph_nodes: list[np.ndarray] = []
        self.sph_centre: list[np.ndarray] = []
        self.origins: list[np.ndarray] = []        # one (3,) per linear fibre
        self.origin_muscle: list[int] = []
        self.centres: list[np.ndarray] = []
        self.centre_muscle: list[int] = []
        self.centre_dir: list[np.ndarray] = []
        self.centre_span: list[tuple[float, float]] = []
        self.axis: list[tuple] = []                # (a, b, muscle) node refs along each middle axis
        self.mid_nodes: dict[str, np.ndarray] = {}  # muscle name -> node refs of its middle axis
        self.attachments: list[tuple] = []         # per muscle: (skin, a, b, u, w, muscle) arrays
        self.offset = 0                            # nodes added so far

    def build(self) -> MuscleLayer:
        """Every muscle's nodes and attachments, then the layer with springs and couplings."""
        for k, m in enumerate(self.muscles):
            fib = np.asarray(m.fibres, dtype=float)
            rows, cols = m.rows, m.cols
            ids = self.offset + np.arange(rows * cols).reshape(rows, cols)
            self.rest.append(fib.reshape(-1, 3))
            self.node_muscle.append(np.full(rows * cols, k))
            self.node_mandible.append(np.full(rows * cols, m.bone == "mandible"))
            if m.kind == "linear":
                chain, segs_a, segs_b = self.add_linear(k, m, fib, ids)
            else:
                chain, segs_a, segs_b = self.add_sphincter(k, m, ids)
            self.mid_nodes[m.name] = chain
            for a, b in zip(chain[:-1], chain[1:]):
                self.axis.append((a, b, k))
            self.attach(k, m, segs_a, segs_b)
            self.offset += rows * cols
        layer = self.assemble()
        self.add_axis_springs(layer)
        self.add_couplings(layer)
        self.add_attachments(layer)
        return layer

    def add_linear(self, k: int, m, fib: np.ndarray, ids: np.ndarray) -> tuple:
        """A linear muscle: its bone origins, the target table along each fibre; (axis chain, segment ends)."""
        rows, cols = m.rows, m.cols
        o0 = len(self.origins)
        self.origins.extend(np.asarray(m.origin, dtype=float))
        self.origin_muscle.extend([k] * cols)
        orefs = -1 - (o0 + np.arange(cols))                         # origin refs (kinematic)
        poly = np.concatenate([np.asarray(m.origin, float)[None], fib], axis=0)   # (rows+1, cols, 3)
        seg = np.linalg.norm(np.diff(poly, axis=0), axis=2)                        # (rows, cols)
        s = np.concatenate([np.zeros((1, cols)), np.cumsum(seg, axis=0)], axis=0)  # arc length
        # Target of node (r, c) at shortening f: the point at arc length s(1-f) on its rest polyline.
        tab = np.empty((N_LEVELS, rows, cols, 3))
        for c in range(cols):
            for d in range(3):
                tab[:, :, c, d] = np.interp(s[1:, c][None] * (1 - self.levels[:, None]), s[:, c], poly[:, c, d])
        self.lin_nodes.append(ids.reshape(-1))
        self.lin_table.append(tab.reshape(N_LEVELS, -1, 3))
        mid = cols // 2
        chain = np.concatenate([[orefs[mid]], ids[:, mid]])
        return chain, np.concatenate([orefs[None], ids[:-1]], axis=0), ids     # segments along every fibre

    def add_sphincter(self, k: int, m, ids: np.ndarray) -> tuple:
        """A sphincter: its centre and the line it travels; (axis chain, segment ends around every ring)."""
        rows, cols = m.rows, m.cols
        self.centres.append(np.asarray(m.centre, dtype=float))
        self.centre_muscle.append(k)
        extra = m.extra if isinstance(m.extra, dict) else {}
        direction = np.asarray(extra.get("centre_direction", [0.0, 0.0, 1.0]), dtype=float).reshape(3)
        direction = direction / max(np.linalg.norm(direction), 1e-12)
        lo, hi = (float(v) for v in extra.get("centre_line_mm", (0.0, 0.0)))   # travel at shift -1 / +1
        self.centre_dir.append(direction)
        self.centre_span.append((lo * self.size_scale, hi * self.size_scale))
        self.sph_nodes.append(ids.reshape(-1))
        self.sph_centre.append(np.full(rows * cols, len(self.centres) - 1))
        if cols < 2:
            return ids[rows // 2], ids[:-1], ids[1:]
        return ids[rows // 2], ids[:, :-1], ids[:, 1:]

    def positions(self, refs: np.ndarray) -> np.ndarray:
        """(n, 3) positions of node refs added so far (ref < 0: origin -1-ref)."""
        all_pos = np.concatenate(self.rest)
        org = np.asarray(self.origins, float).reshape(-1, 3)
        refs = np.asarray(refs).reshape(-1)
        return np.where((refs >= 0)[:, None], all_pos[np.maximum(refs, 0)], org[np.maximum(-1 - refs, 0)]
                        if len(org) else 0.0)

    def attach(self, k: int, m, segs_a, segs_b) -> None:
        """Skin attachments: each insertion vertex to the closest point of the muscle's fibre segments."""
        sa, sb = np.asarray(segs_a).reshape(-1), np.asarray(segs_b).reshape(-1)
        ins = np.asarray(m.insertion, dtype=np.int64)
        seg, u = _closest_on_segments(self.skin_vertices[ins], self.positions(sa), self.positions(sb))
        self.attachments.append((ins, sa[seg], sb[seg], u, np.asarray(m.insertion_weights, float),
                                 np.full(len(ins), k, np.int64)))

    def assemble(self) -> MuscleLayer:
        """The layer's node, origin and centre arrays, and the fibre tables."""
        layer = MuscleLayer(
            names=self.names, kinds=[m.kind for m in self.muscles], rest=np.concatenate(self.rest),
            node_muscle=np.concatenate(self.node_muscle), node_mandible=np.concatenate(self.node_mandible),
            origins=np.asarray(self.origins, float).reshape(-1, 3),
            origin_muscle=np.asarray(self.origin_muscle, np.int64),
            centres=np.asarray(self.centres, float).reshape(-1, 3),
            centre_muscle=np.asarray(self.centre_muscle, np.int64),
            centre_dir=np.asarray(self.centre_dir, float).reshape(-1, 3),
            centre_span=np.asarray(self.centre_span, float).reshape(-1, 2))
        if self.lin_nodes:
            layer.lin_nodes = np.concatenate(self.lin_nodes)
            layer.lin_table = np.concatenate(self.lin_table, axis=1)
        if self.sph_nodes:
            layer.sph_nodes = np.concatenate(self.sph_nodes)
            layer.sph_centre = np.concatenate(self.sph_centre)
        return layer

    def add_axis_springs(self, layer: MuscleLayer) -> None:
        """Springs along each middle axis, at their rest lengths."""
        if not self.axis:
            return

        def ref_pos(r):
            return layer.rest[r] if r >= 0 else layer.origins[-1 - r]

        layer.axis_a, layer.axis_b, layer.axis_muscle = (np.array(x, np.int64) for x in zip(*self.axis))
        layer.axis_len = np.array([np.linalg.norm(ref_pos(a) - ref_pos(b)) for a, b, _ in self.axis])

    def add_couplings(self, layer: MuscleLayer) -> None:
        """Merged muscles share a node: the closest pair of middle-axis nodes of the two."""
        names = self.names
        pairs = sorted({tuple(sorted((names.index(m.name), names.index(o)))) for m in self.muscles
                        for o in m.merged_with})
        ca, cb = [], []
        for i, j in pairs:
            a = np.array([r for r in self.mid_nodes[names[i]] if r >= 0])
            b = np.array([r for r in self.mid_nodes[names[j]] if r >= 0])
            d = np.linalg.norm(layer.rest[a][:, None] - layer.rest[b][None], axis=2)
            ia, ib = np.unravel_index(d.argmin(), d.shape)
            ca.append(a[ia])
            cb.append(b[ib])
        layer.couple_a, layer.couple_b = np.array(ca, np.int64), np.array(cb, np.int64)

    def add_attachments(self, layer: MuscleLayer) -> None:
        """The skin attachments of every muscle, joined."""
        skin, a, b, u, w, muscle = (np.concatenate(x) for x in zip(*self.attachments))
        layer.att_skin, layer.att_a, layer.att_b = skin.astype(np.int64), a.astype(np.int64), b.astype(np.int64)
        layer.att_u, layer.att_w, layer.att_muscle = u, w, muscle
