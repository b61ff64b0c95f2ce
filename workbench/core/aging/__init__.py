"""Growth and aging of an anatomical head from anthropometric norms (paper §7–8)."""
from workbench.core.aging.age import AgingResult, age_head, age_series, aging_range, series_ages
from workbench.core.aging.strength import muscle_strength_scale
from workbench.core.aging.targets import Target, puff_factor

__all__ = ["AgingResult", "Target", "age_head", "age_series", "aging_range", "muscle_strength_scale",
           "puff_factor", "series_ages"]
