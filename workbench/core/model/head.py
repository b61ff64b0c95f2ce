"""The anatomical head model (paper §3) and its deformation by a landmark warp (paper §5.2).

Every head the workbench makes derives from the reference head: the skin keeps the reference's vertex and
triangle order, so muscles, expressions and aging work on all of them.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from workbench.core.geometry.mesh import Mesh
from workbench.core.model.deform import warp_head
from workbench.core.model.parts import BONES, PARTS, LandmarkSet, Muscle

__all__ = ["BONES", "PARTS", "HeadModel", "LandmarkSet", "Muscle"]

@dataclass
class HeadModel:
    """Skin, skull, mandible, eyes, teeth, tongue (all in mm, standard frame), landmarks, muscles, metadata."""

    skin: Mesh
    skull: Mesh
    mandible: Mesh
    eyes: Mesh
    upper_teeth: Mesh
    lower_teeth: Mesh
    tongue: Mesh
    skin_landmarks: LandmarkSet
    skull_landmarks: LandmarkSet
    # skull landmark name -> paired skin landmark name (soft-tissue depth is measured between them)
    pairs: dict
    feature_mesh: np.ndarray           # (K, 3) indices into skin_landmarks.names
    muscles: list
    jaw_hinge: np.ndarray              # (2, 3): right and left condyle centres; the mandible's rotation axis
    eye_centres: np.ndarray            # (2, 3): right and left eyeball centres
    thickness_scale: dict = field(default_factory=dict)    # skull landmark -> factor on its soft-tissue depth
    metadata: dict = field(default_factory=dict)           # age, sex, provenance, units, history
    # Similarity from the standard frame (mm) to the scan's own frame and units; identity for the reference.
    standard_to_scan: np.ndarray = field(default_factory=lambda: np.eye(4))
    # Per-skin-vertex fields (fit distance, aging spread, ...), each (V,) or (V, k).
    skin_fields: dict = field(default_factory=dict)
    # Landmark status for reports and the GUI: name -> placed | predicted | mid-air | refined | reference.
    landmark_status: dict = field(default_factory=dict)

    def part(self, name: str) -> Mesh:
        if name not in PARTS:
            raise KeyError(f"unknown head part {name!r}; parts are {', '.join(PARTS)}")
        return getattr(self, name)

    def copy(self) -> HeadModel:
        return replace(
            self, **{p: self.part(p).copy() for p in PARTS},
            skin_landmarks=self.skin_landmarks.copy(), skull_landmarks=self.skull_landmarks.copy(),
            pairs=dict(self.pairs), feature_mesh=self.feature_mesh.copy(),
            muscles=[m.copy() for m in self.muscles], jaw_hinge=self.jaw_hinge.copy(),
            eye_centres=self.eye_centres.copy(), thickness_scale=dict(self.thickness_scale),
            metadata=_deepcopy_json(self.metadata), standard_to_scan=self.standard_to_scan.copy(),
            skin_fields={k: np.array(v, copy=True) for k, v in self.skin_fields.items()},
            landmark_status=dict(self.landmark_status))

    # -- convenient views -------------------------------------------------------------------------
    def skin_landmark_positions(self) -> dict:
        return self.skin_landmarks.positions(self)

    def skull_landmark_positions(self) -> dict:
        return self.skull_landmarks.positions(self)

    def landmark_positions(self) -> dict:
        """All landmarks, skin and skull: name -> (3,) in mm."""
        out = self.skin_landmark_positions()
        out.update(self.skull_landmark_positions())
        return out

    @property
    def age(self) -> float:
        return float(self.metadata.get("age", 25.0))

    @property
    def sex(self) -> str:
        return str(self.metadata.get("sex", "f"))

    def soft_tissue_depths(self) -> dict:
        """skull landmark -> distance (mm) to its paired skin landmark."""
        skin, skull = self.skin_landmark_positions(), self.skull_landmark_positions()
        return {b: float(np.linalg.norm(skin[s] - skull[b])) for b, s in self.pairs.items()
                if b in skull and s in skin}

    # -- deformation (paper §5.2) -----------------------------------------------------------------
    def warped(self, warp, thickness_scale: dict | None = None) -> HeadModel:
        """A new head deformed by ``warp`` (anything with ``transform((m,3)) -> (m,3)``), structure included."""
        return warp_head(self, warp, thickness_scale)

    def with_skin_vertices(self, vertices: np.ndarray) -> HeadModel:
        """Same head with a new skin shape (e.g. a simulated frame); other parts unchanged."""
        head = self.copy()
        head.skin = self.skin.with_vertices(vertices)
        return head


def _deepcopy_json(value):
    import copy

    return copy.deepcopy(value)
