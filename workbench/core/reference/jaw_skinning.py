"""Opening the mouth of a head: the mandible rotates about the hinge axis through both condyles.

The skin follows by linear-blend skinning with the MakeHuman rig's jaw weights (``skin_fields['jaw_weight']``);
this is the skin model the reference head is checked against (mandible under the skin up to 28°).
"""
from __future__ import annotations

import numpy as np

from workbench.core.errors import InputError
from workbench.core.geometry.mesh import Mesh


def hinge_rotation(hinge: np.ndarray, degrees: float):
    """(scipy Rotation, centre): opening by ``degrees`` about the right → left condyle axis (chin goes down)."""
    from scipy.spatial.transform import Rotation

    hinge = np.asarray(hinge, float).reshape(2, 3)
    axis = hinge[1] - hinge[0]
    if np.linalg.norm(axis) < 1e-9:
        raise InputError("the jaw hinge's two condyles coincide; the head's jaw_hinge is damaged.")
    return Rotation.from_rotvec(np.radians(degrees) * axis / np.linalg.norm(axis)), hinge.mean(0)


def rotate_about_hinge(vertices: np.ndarray, hinge: np.ndarray, degrees: float) -> np.ndarray:
    rot, c = hinge_rotation(hinge, degrees)
    return rot.apply(np.asarray(vertices, float) - c) + c


def opened_skin(skin: Mesh, jaw_weight: np.ndarray, hinge: np.ndarray, degrees: float) -> Mesh:
    """The skin with the mouth opened by ``degrees`` (linear-blend skinning with the jaw weights)."""
    v = skin.vertices
    w = np.asarray(jaw_weight, float).reshape(-1)
    if len(w) != len(v):
        raise InputError(f"jaw weights have {len(w)} entries for a skin of {len(v)} vertices.")
    return skin.with_vertices(v + w[:, None] * (rotate_about_hinge(v, hinge, degrees) - v))


def open_mouth(head, degrees: float):
    """A copy of ``head`` with the mandible and lower teeth rotated by ``degrees`` and the skin following."""
    if "jaw_weight" not in head.skin_fields:
        raise InputError("this head has no jaw skinning weights (skin_fields['jaw_weight']); it cannot open its "
                         "mouth. Heads derived from the bundled reference carry them.")
    out = head.copy()
    out.skin = opened_skin(head.skin, head.skin_fields["jaw_weight"], head.jaw_hinge, degrees)
    for part in ("mandible", "lower_teeth"):
        mesh = head.part(part)
        setattr(out, part, mesh.with_vertices(rotate_about_hinge(mesh.vertices, head.jaw_hinge, degrees)))
    return out
