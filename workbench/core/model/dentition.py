"""The dentition by age: primary teeth, the mixed dentition and unerupted crowns, not an adult's teeth made smaller.

The reference has the 28 permanent crowns (FDI 11-17, 21-27, 31-37, 41-47; one mesh per tooth slot, its number
in ``vertex_data["tooth"]``). Aged, every slot shows the tooth a child of that age has there:

- *unerupted*: a crown still in its crypt, drawn small (CRYPT_SCALE) and sunk into the jaw past its root end, so
  a 3-year-old shows no permanent molars and a 1-year-old only the incisors that have come through;
- *primary*: slots 1-5 carry the primary incisors, canine and molars (FDI 51-55 ... 81-85), their crowns
  narrower than the permanent ones by Wheeler's ratio of mesiodistal widths (primary molars, in the premolars'
  slots, keep the slot's width), about mid-tooth;
- *permanent*: the adult crown.

Between the states the slot blends linearly over the eruption window (primary: crypt -> primary; the change of
teeth: primary -> permanent from the first shedding age to the end of the successor's eruption; molars: crypt
-> permanent). Times: the American Dental Association's eruption charts (JADA 2005;136:1619 primary,
2006;137:127 permanent), from Logan & Kronfeld (1933) as modified by McCall & Schour; widths: Nelson, *Wheeler's
Dental Anatomy, Physiology and Occlusion* (10th ed., 2015), tables of the primary and permanent teeth.

Each state is a per-tooth scaling about a point on the tooth's own axis plus a shift along it, so it keeps the
tooth's place in the arch (its centroid across the axis) and can be undone exactly: a head records the age its
teeth show (``metadata["dentition_age"]``; none = the permanent crowns), and aging undoes that age's states
on the source head, warps the permanent crowns with the face and then applies the target age's states. Not
modelled: the successors' crypts beneath the primary teeth, the shape of primary crowns (the slot's crown is
scaled), the arch's own growth (it follows the face's warp).
"""
from __future__ import annotations

import dataclasses

import numpy as np

DENTITION_KEY = "dentition_age"      # metadata: the age whose teeth the head shows (absent: the permanent crowns)
CRYPT_SCALE = 0.02                   # an unerupted crown is not drawn: shrunk to a speck in its crypt ...
CRYPT_SINK = 0.3                     # ... this share of the tooth's length past its root end, in the bone
MID = 0.5                            # erupted teeth scale about mid-tooth: the edge recedes, the root shortens

# Per slot (1 central incisor ... 7 second molar): primary eruption (start, end) years or None, first shedding age,
# permanent eruption (start, end), primary / permanent mesiodistal crown width (Wheeler's means).
UPPER = (((8 / 12, 12 / 12), 6.0, (7.0, 8.0), 6.5 / 8.5),
         ((9 / 12, 13 / 12), 7.0, (8.0, 9.0), 5.1 / 6.5),
         ((16 / 12, 22 / 12), 10.0, (11.0, 12.0), 7.0 / 7.5),
         ((13 / 12, 19 / 12), 9.0, (10.0, 11.0), 1.0),        # primary first molar, in the first premolar's slot
         ((25 / 12, 33 / 12), 10.0, (10.0, 12.0), 1.0),       # primary second molar / second premolar
         (None, 6.0, (6.0, 7.0), 1.0),                        # first permanent molar (no predecessor: the
         (None, 12.0, (12.0, 13.0), 1.0))                     # "shedding" age is its eruption's start)
LOWER = (((6 / 12, 10 / 12), 6.0, (6.0, 7.0), 4.2 / 5.0),
         ((10 / 12, 16 / 12), 7.0, (7.0, 8.0), 4.1 / 5.5),
         ((17 / 12, 23 / 12), 9.0, (9.0, 10.0), 5.0 / 7.0),
         ((14 / 12, 18 / 12), 9.0, (10.0, 12.0), 1.0),
         ((23 / 12, 31 / 12), 10.0, (11.0, 12.0), 1.0),
         (None, 6.0, (6.0, 7.0), 1.0),
         (None, 11.0, (11.0, 13.0), 1.0))
CRYPT = (CRYPT_SCALE, 1.0, CRYPT_SINK)       # (scale, pivot along the tooth from its edge, shift past the pivot)
PERMANENT = (1.0, MID, 0.0)


def _blend(a: tuple, b: tuple, t: float) -> tuple:
    t = float(np.clip(t, 0.0, 1.0))
    return tuple((1.0 - t) * x + t * y for x, y in zip(a, b))


def slot_state(fdi: int, age: float) -> tuple[float, float, float]:
    """(scale, pivot, sink) of tooth slot ``fdi`` (permanent FDI number) at ``age`` years; (1, ., 0) is the
    permanent crown as built."""
    quadrant, slot = divmod(int(fdi), 10)
    table = UPPER if quadrant in (1, 2) else LOWER
    primary, shed, (p0, p1), ratio = table[slot - 1]
    a = float(age)
    if primary is None:
        return _blend(CRYPT, PERMANENT, (a - p0) / (p1 - p0))
    baby = (ratio, MID, 0.0)
    if a <= shed:
        return _blend(CRYPT, baby, (a - primary[0]) / (primary[1] - primary[0]))
    return _blend(baby, PERMANENT, (a - shed) / (p1 - shed))


def describe(age: float) -> dict:
    """FDI numbers of the teeth a child of ``age`` shows: {"primary": [...], "permanent": [...], "erupting":
    [...], "unerupted": [...]} (primary teeth by their own numbers, 51-85)."""
    out: dict = {kind: [] for kind in ("primary", "permanent", "erupting", "unerupted")}
    for quadrant in (1, 2, 3, 4):
        table = UPPER if quadrant in (1, 2) else LOWER
        for slot, (primary, shed, (p0, p1), _) in enumerate(table, start=1):
            a, fdi = float(age), 10 * quadrant + slot
            if primary is not None and a < shed:
                kind = ("unerupted" if a <= primary[0] else "erupting" if a < primary[1] else "primary")
                out[kind].append(10 * (quadrant + 4) + slot)
            elif a >= p1:
                out["permanent"].append(fdi)
            elif primary is None and a <= p0:
                out["unerupted"].append(fdi)
            else:
                out["erupting"].append(fdi)
    return out


def _apply(vertices: np.ndarray, ids: np.ndarray, root_up: bool, state_from, state_to) -> np.ndarray:
    """Teeth ``vertices`` (one row of teeth) moved from the per-tooth states ``state_from`` (T, 3) to
    ``state_to`` (T, 3), tooth t being the t-th of ``np.unique(ids)``."""
    u = np.array([0.0, 1.0 if root_up else -1.0, 0.0])          # from the biting edge towards the root
    _, tooth = np.unique(ids, return_inverse=True)
    n = np.bincount(tooth).astype(float)
    along = vertices @ u
    edge = np.full(len(n), np.inf)
    np.minimum.at(edge, tooth, along)
    end = np.full(len(n), -np.inf)
    np.maximum.at(end, tooth, along)
    across = vertices - along[:, None] * u                          # the tooth's place in the arch stays
    centre = np.stack([np.bincount(tooth, across[:, k]) for k in range(3)], 1) / n[:, None]
    (f0, p0, s0), (f1, p1, s1) = np.asarray(state_from).T, np.asarray(state_to).T
    length = (end - edge) / f0                                      # the permanent crown's length
    edge_built = edge - (p0 * (1.0 - f0) + s0) * length             # and its biting edge, along u
    pivot0 = edge_built + p0 * length
    built = pivot0[tooth] + (along - s0[tooth] * length[tooth] - pivot0[tooth]) / f0[tooth]
    pivot1 = edge_built + p1 * length
    moved = pivot1[tooth] + f1[tooth] * (built - pivot1[tooth]) + s1[tooth] * length[tooth]
    scale_across = (f1 / f0)[tooth][:, None]
    return centre[tooth] + scale_across * (across - centre[tooth]) + moved[:, None] * u


def set_dentition(head, age_from: float | None, age_to: float | None) -> bool:
    """Give ``head`` (in place) the teeth of ``age_to`` from those of ``age_from`` (None: the permanent crowns);
    False, and the head left as it is, when its teeth carry no FDI numbers."""
    numbered = False
    for part, root_up in (("upper_teeth", True), ("lower_teeth", False)):
        mesh = head.part(part)
        ids = (mesh.vertex_data or {}).get("tooth")
        if ids is None or not len(mesh.vertices):
            continue
        numbered = True
        numbers = np.unique(ids)
        before = [PERMANENT if age_from is None else slot_state(t, age_from) for t in numbers]
        after = [PERMANENT if age_to is None else slot_state(t, age_to) for t in numbers]
        if np.allclose(before, after):
            continue
        setattr(head, part, mesh.with_vertices(_apply(mesh.vertices, np.asarray(ids), root_up, before, after)))
    if numbered:
        head.metadata = {k: v for k, v in head.metadata.items() if k != DENTITION_KEY}
        if age_to is not None:
            head.metadata[DENTITION_KEY] = float(age_to)
    return numbered


def with_permanent_teeth(head):
    """``head`` itself, or a shallow copy with its teeth back in their permanent form when it records the age its
    teeth show: aging warps the permanent crowns and sets the target age's teeth afterwards, so a crown shrunk to
    a speck is never warped and then scaled up again (which would magnify the warp's small distortions)."""
    age = (head.metadata or {}).get(DENTITION_KEY)
    if age is None:
        return head
    out = dataclasses.replace(head)
    set_dentition(out, float(age), None)
    return out


KINDS = ("primary", "permanent", "erupting", "unerupted")


def counts(teeth: dict) -> str:
    """'20 primary, 8 unerupted' of a :func:`describe` dict (the GUI's preview line)."""
    return ", ".join(f"{len(teeth[k])} {k}" for k in KINDS if teeth.get(k))


def summary(age: float, teeth: dict | None = None) -> str:
    """One line for the CLI and the report: the teeth ``teeth`` (a :func:`describe` dict, as an aging step
    recorded it; default: the chart's at ``age``) by FDI number."""
    teeth = describe(age) if teeth is None else teeth
    parts = [f"{kind} {len(teeth[kind])} ({', '.join(str(n) for n in sorted(teeth[kind]))})"
             for kind in KINDS if teeth.get(kind)]
    return f"dentition at {age:g} y (ADA eruption charts): " + "; ".join(parts)
