"""Tissue and muscle parameters of the mass-spring face (paper §4.2), with documented defaults and age scaling.

Units: lengths in mm, masses in g, time in s, stiffness in g/s² (= mN/m), damping in 1/s.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from workbench.core.errors import InputError

DEFAULT_DT = 0.008          # s: the real-time step (125 updates per simulated second)


@dataclass(frozen=True)
class TissueParameters:
    """Defaults give a face that settles within ~0.2 s and follows a full contraction by several mm."""

    vertex_mass: float = 1.0              # g per skin vertex (uniform: the result scales with the head)
    muscle_node_mass: float = 4.0         # g per muscle-layer node (a slab of muscle; sets the stable step)
    edge_stiffness: float = 1500.0        # skin mesh edges (g/s²)
    bending_stiffness: float = 5000.0     # skin bending: k_b/2 |L x - L x_rest|², L the umbrella operator
    anchor_stiffness: float = 100.0       # skin → skull/mandible tethers (× median depth / local depth)
    volume_stiffness: float = 1500.0      # skin-to-bone normal springs: keep the tissue thickness (volume)
    attachment_stiffness: float = 6000.0  # skin → muscle layer, times the insertion weight
    muscle_drive_stiffness: float = 20000.0  # muscle node → its contracted shape at full activation
    muscle_axis_stiffness: float = 4000.0    # springs along each muscle's middle axis; merged muscles coupled
    damping: float = 20.0                 # 1/s: velocity damping of the skin
    muscle_damping_ratio: float = 0.7     # muscle nodes' damping as a fraction of critical (viscous muscle)
    skin_thickness: float = 2.0           # mm: skin layer above the muscles
    muscle_layer_thickness: float = 3.0   # mm: muscle layer; skin + muscle is the least clearance over bone
    linear_shortening: float = 0.35       # fraction a linear muscle shortens at contraction 1
    sphincter_shortening: float = 0.30    # fraction a sphincter's radius shrinks at contraction 1
    strength_scale: float = 1.0           # multiplies every contraction (aging: young children move less, §8)
    stiffness_scale: float = 1.0          # multiplies every stiffness (aging: skin elasticity)

    # Offered ranges (the GUI sliders and CLI accept these; tests run at the extremes).
    LIMITS = {"stiffness_scale": (0.25, 4.0), "strength_scale": (0.0, 1.5), "damping": (5.0, 200.0),
              "muscle_damping_ratio": (0.1, 2.0)}

    def validated(self) -> TissueParameters:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or value != value or value < 0:
                raise InputError(f"simulation parameter {f.name} = {value!r} must be a number ≥ 0.")
        for name, (lo, hi) in self.LIMITS.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise InputError(f"simulation parameter {name} = {value} is outside the offered range "
                                 f"[{lo}, {hi}]; choose a value inside it.")
        if self.vertex_mass <= 0 or self.muscle_node_mass <= 0:
            raise InputError("simulation masses must be > 0.")
        if not 0 < self.linear_shortening < 1 or not 0 < self.sphincter_shortening < 1:
            raise InputError("muscle shortening fractions must lie strictly between 0 and 1.")
        return self

    def stiffness(self, name: str) -> float:
        return float(getattr(self, name)) * self.stiffness_scale

    def to_dict(self) -> dict:
        return asdict(self)

    def with_changes(self, **changes) -> TissueParameters:
        return replace(self, **changes).validated()


def age_scales(age: float) -> dict:
    """Age factors used when the aging step wrote none: children move less (§8), old skin is less elastic.

    Muscle strength: 0.6 at age 1 rising linearly to 1.0 at age 12; stiffness: 1.0 up to 40, falling linearly
    to 0.7 at 80 (loss of elastin).
    """
    age = float(age)
    strength = 1.0 if age >= 12 else 0.6 + 0.4 * max(0.0, age - 1.0) / 11.0
    stiffness = 1.0 if age <= 40 else max(0.7, 1.0 - 0.3 * (age - 40.0) / 40.0)
    return {"strength_scale": strength, "stiffness_scale": stiffness}


def parameters_for_head(head, base: TissueParameters | None = None) -> TissueParameters:
    """Defaults scaled for the head's age; ``metadata['muscle_strength_scale']`` (from aging) wins if present."""
    base = base or TissueParameters()
    scales = age_scales(head.age)
    meta = head.metadata or {}
    strength = float(meta.get("muscle_strength_scale", scales["strength_scale"]))
    stiffness = float(meta.get("tissue_stiffness_scale", scales["stiffness_scale"]))
    return base.with_changes(strength_scale=base.strength_scale * strength,
                             stiffness_scale=base.stiffness_scale * stiffness)
