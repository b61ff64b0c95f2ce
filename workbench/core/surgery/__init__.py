"""Orthognathic surgery preview: bone segments cut from the head's skull landmarks and moved by planned amounts
(mm, degrees), the soft tissue following by a quasi-static solve of the mass-spring tissue, a full head back.

``operate(head, SurgicalPlan(mandible_advance=6, genioplasty_advance=3))`` gives a ``SurgeryResult``.
"""
from workbench.core.surgery.moves import LIMITS, CutPlane, FreeSegment, SurgicalPlan
from workbench.core.surgery.operate import SurgeryResult, operate, soft_to_hard_ratios
from workbench.core.surgery.segments import BoneSegments
from workbench.core.surgery.soft_tissue import SoftTissueSolve

__all__ = ["LIMITS", "BoneSegments", "CutPlane", "FreeSegment", "SoftTissueSolve", "SurgeryResult",
           "SurgicalPlan", "operate", "soft_to_hard_ratios"]
