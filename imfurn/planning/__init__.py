"""Whole-body motion planning for handling furniture (paper section IV).

Public API::

    Planner(robot, world_map, config).plan(model, furniture_pose, q0) -> Plan
    PlannerConfig           # parameters, baselines included
    Plan                    # JSON-serialisable result (save / load)

The plan's figure is :func:`imfurn.report.plan` (the report sits above planning).
"""

from imfurn.planning.plan import Plan
from imfurn.planning.planner import (
    MAX_OPENING,
    MAX_START_DISTANCE,
    Planner,
    PlannerConfig,
    TaskGeometry,
    check_start,
    check_target_opening,
    convex_signed_distance,
    furniture_pose,
)

__all__ = [
    "MAX_OPENING",
    "MAX_START_DISTANCE",
    "Plan",
    "Planner",
    "PlannerConfig",
    "TaskGeometry",
    "check_start",
    "check_target_opening",
    "convex_signed_distance",
    "furniture_pose",
]
