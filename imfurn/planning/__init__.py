"""Whole-body motion planning for handling furniture (paper section IV).

Public API::

    Planner(robot, world_map, config).plan(model, furniture_pose, q0) -> Plan
    PlannerConfig           # parameters, baselines included
    Plan                    # JSON-serialisable result (save / load)
    plan_figure(plan, model, path)   # top view + clearance and C along the plan (PNG)
"""

from imfurn.planning.figure import plan_figure
from imfurn.planning.plan import Plan
from imfurn.planning.planner import (
    Planner,
    PlannerConfig,
    TaskGeometry,
    convex_signed_distance,
    furniture_pose,
)

__all__ = [
    "Plan",
    "Planner",
    "PlannerConfig",
    "TaskGeometry",
    "convex_signed_distance",
    "furniture_pose",
    "plan_figure",
]
