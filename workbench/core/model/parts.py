"""The parts a head is made of: part names, a muscle's grid on the skin, named surface landmarks."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from workbench.core.errors import HeadFileError
from workbench.core.geometry.mesh import Mesh, SurfacePoints


class HasParts(Protocol):
    """Anything with named meshes, as HeadModel (model/head.py, which builds on this module)."""

    def part(self, name: str) -> Mesh: ...

PARTS = ("skin", "skull", "mandible", "eyes", "upper_teeth", "lower_teeth", "tongue")
BONES = ("skull", "mandible")
JAW_PARTS = ("mandible", "lower_teeth", "tongue")     # the parts the jaw carries when it turns


@dataclass
class Muscle:
    """One virtual muscle: a grid painted on the skin, its shape rebuilt from the space under the skin.

    ``grid`` holds rows × cols skin surface points, row-major. Linear muscles: rows run along the fibres from
    the origin (row 0, attached to ``bone``) to the insertion (last row); columns are fibres. Sphincter
    muscles: columns run around the ring, rows from the outer edge inwards; ``centre`` is the centre of
    contraction. ``fibres`` (rows, cols, 3) and ``origin``/``centre`` are derived by
    ``workbench.core.model.muscles.rebuild_muscles`` and follow every deformation.
    """

    name: str
    kind: str                          # "linear" | "sphincter"
    bone: str                          # "skull" | "mandible": where the origin attaches
    rows: int
    cols: int
    grid: SurfacePoints                # rows*cols points on the skin
    depth: float = 0.5                 # fraction of local soft-tissue depth at which the muscle lies
    insertion: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))        # skin vertex ids
    insertion_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))          # same length
    merged_with: list = field(default_factory=list)
    fibres: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    origin: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    extra: dict = field(default_factory=dict)    # JSON-able parameters (e.g. centre line of orbicularis oris)

    def copy(self) -> Muscle:
        return replace(
            self, grid=SurfacePoints(self.grid.triangles.copy(), self.grid.barycentric.copy()),
            insertion=self.insertion.copy(), insertion_weights=self.insertion_weights.copy(),
            merged_with=list(self.merged_with), fibres=self.fibres.copy(), origin=self.origin.copy(),
            centre=np.array(self.centre, dtype=float), extra=dict(self.extra))


@dataclass
class LandmarkSet:
    """Named points fixed to a surface. ``meshes[i]`` names the part each point lies on (skin, skull, mandible)."""

    names: list
    points: SurfacePoints
    meshes: list

    def __post_init__(self):
        if not (len(self.names) == len(self.points) == len(self.meshes)):
            raise HeadFileError("landmark names, surface points and mesh labels differ in number.")

    def index(self, name: str) -> int:
        return self.names.index(name)

    def positions(self, head: HasParts) -> dict:
        """name -> (3,) position on the head's current meshes."""
        out = {}
        meshes = np.asarray(self.meshes)
        for part in set(self.meshes):
            sel = np.flatnonzero(meshes == part)
            pos = self.points.subset(sel).positions(head.part(part))
            out.update({self.names[i]: pos[k] for k, i in enumerate(sel)})
        return out

    def array(self, head: HasParts) -> np.ndarray:
        pos = self.positions(head)
        return np.array([pos[n] for n in self.names]).reshape(-1, 3)

    def copy(self) -> LandmarkSet:
        return LandmarkSet(list(self.names), SurfacePoints(self.points.triangles.copy(),
                                                           self.points.barycentric.copy()), list(self.meshes))
