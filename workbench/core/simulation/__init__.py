"""Muscle-driven, physics-based facial animation (paper §3, §4): a mass-spring face integrated by Verlet leapfrog.

``simulate(head, Timeline.expression(load_expression("smile"), 1.0))`` gives an ``Animation`` (skin per frame).
"""
from workbench.core.simulation.expressions import list_expressions, load_expression, load_keyframes, pose_from_dict
from workbench.core.simulation.integrator import Simulator
from workbench.core.simulation.jaw import jaw_rotation, rotate_mandible
from workbench.core.simulation.keyframes import Pose, Timeline
from workbench.core.simulation.parameters import DEFAULT_DT, TissueParameters, age_scales, parameters_for_head
from workbench.core.simulation.run import Animation, frame_times, simulate
from workbench.core.simulation.tissue import SpringSystem, build_system

__all__ = ["Animation", "DEFAULT_DT", "Pose", "Simulator", "SpringSystem", "Timeline", "TissueParameters",
           "age_scales", "build_system", "frame_times", "jaw_rotation", "list_expressions", "load_expression",
           "load_keyframes",
           "parameters_for_head", "pose_from_dict", "rotate_mandible", "simulate"]
