"""The planner's parameters, grouped by the stage that reads them (SI units; "per step" = per
opening step).

In: keywords, flat (``PlannerConfig(store=False, lam=0.5)``, the names of before the groups)
or by group (``PlannerConfig(handling={"lam": 0.5})``).  Out: a :class:`PlannerConfig` whose
groups are handed to the stages; every flat name stays readable as an attribute and
:meth:`PlannerConfig.flat` gives the flat record a :class:`~imfurn.planning.plan.Plan` stores.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from imfurn.planning.inputs import MAX_STEPS
from imfurn.planning.manipulability import CMode, ErrorModel

__all__ = [
    "ApproachConfig",
    "FallbackConfig",
    "FurnitureConfig",
    "HandlingConfig",
    "InitialPoseConfig",
    "PlannerConfig",
    "RepulsionConfig",
    "StoreConfig",
]


class _Group(BaseModel):
    model_config = ConfigDict(extra="forbid")


class HandlingConfig(_Group):
    """The eq. (1) loop: null-space terms, damped least squares, tolerances, step bounds."""

    lam: float = Field(1.0, ge=0, description="lambda of eq. 1")
    K: float = Field(1.0, ge=0, description="balance of r against m (eq. 5)")
    w_m: tuple[float, float] = Field(
        (0.5, 0.5), description="w11, w12 of eq. 4, in trial-motion sizes per step"
    )
    m_rule: Literal["gradient", "best"] = "gradient"
    null_space: bool = True
    use_m: bool = True
    use_r: bool = True
    use_limits: bool = True
    tol_pos: float = Field(1e-3, gt=0, description="sub-iterations stop below this (m)")
    tol_rot: float = Field(2e-3, gt=0, description="... and this rotation error (rad)")
    track_tol: float = Field(2e-3, gt=0, description="a step fails above this error (m)")
    track_tol_rot: float = Field(math.radians(1.0), gt=0)
    max_subiter: int = Field(12, ge=1)
    damping: float = Field(0.02, ge=0, description="largest DLS damping (near singularity)")
    singular_eps: float = Field(0.04, gt=0, description="sigma_min below which damping acts")
    limit_buffer: float = Field(0.25, ge=0, description="joint-limit avoidance zone (rad)")
    limit_gain: float = Field(0.05, ge=0, description="avoidance step at a limit (rad/step)")
    carry_gain: float = Field(
        0.6,
        ge=0,
        description="pull of the base towards its pose carried along with the hand, per step",
    )
    carry_lateral_gain: float = Field(
        2.0, ge=0, description="turn (rad per m) towards a sideways lag from the carried pose"
    )
    posture_gain: float = Field(
        0.1, ge=0, description="pull of the arm back to the initial handling posture, per step"
    )
    max_step: tuple[float, float, float] = Field(
        (0.08, 0.15, 0.25), description="largest v (m), omega (rad), joint step per sub-iter"
    )


class RepulsionConfig(_Group):
    """``r`` of eq. (5), Fig. 8: the push of the platform from obstacles and the board."""

    w_r: tuple[float, float] = Field(
        (0.06, 0.2), description="w21 (m), w22 (rad) of eq. 5 at the required clearance"
    )
    influence: float = Field(0.15, gt=0, description="clearance where r starts to act")
    influence_board: float = Field(
        0.15, gt=0, description="... for the moving board (at least ``influence``)"
    )
    lookahead: int = Field(8, ge=0, description="board openings ahead seen by r (steps)")
    r_margin: float = Field(0.03, ge=0, description="r reaches w_r this far above clearance_min")
    r_max: float = Field(9.0, gt=0, description="cap on r's growth factor (Fig. 8)")


class FallbackConfig(_Group):
    """The cautious retry when every rollout fails (flat names ``fallback_*``)."""

    influence_board: float = Field(
        0.5, gt=0, description="influence_board of the cautious retry when all rollouts fail"
    )
    lookahead: int = Field(50, ge=0, description="lookahead of the cautious retry")
    rollouts: int = Field(8, ge=0, description="rollouts of the cautious retry")


class InitialPoseConfig(_Group):
    """The ring of candidate initial handling poses and how they are scored."""

    sweep_penalty: float = Field(
        0.0, ge=0, description="score added per metre a candidate stands inside the sweep"
    )
    carry_slip_weight: float = Field(
        0.15,
        ge=0,
        description="score added per metre the carried base would slip sideways (diff drive)",
    )
    carry_clear_weight: float = Field(
        5.0, ge=0, description="score added per metre the carried base lacks clearance"
    )
    carry_margin: float = Field(
        0.03, ge=0, description="clearance above clearance_min the carried base should keep"
    )
    candidate_radii: tuple[float, ...] = (0.45, 0.55, 0.65, 0.75, 0.85)
    candidate_bearings_deg: tuple[float, ...] = (-60, -45, -30, -15, 0, 15, 30, 45, 60)
    candidate_headings_deg: tuple[float, ...] = (-90, -60, -30, 0, 30, 60, 90)
    max_ik_candidates: int = Field(40, ge=1)
    max_rollouts: int = Field(20, ge=1, description="initial poses tried by full rollouts")


class FurnitureConfig(_Group):
    """What is assumed of the furniture beyond the model."""

    board_thickness: float = Field(0.02, gt=0, description="assumed board thickness (m)")
    body_depth: float | None = Field(
        0.3, description="assumed furniture body behind the closed board (m); None: map only"
    )


class ApproachConfig(_Group):
    """Driving in and unfolding the arm (the approach; store reuses the back-off)."""

    pregrasp: float = Field(0.08, ge=0, description="pre-grasp standoff along the approach")
    arm_clearance_min: float = Field(
        0.08, ge=0, description="link origins keep this far from obstacles while unfolding"
    )
    link_z_min: float = Field(0.5, description="links below this height (m) are the base's")
    approach_backoff: float = Field(
        0.3, ge=0, description="the arm unfolds this far back along the heading (m)"
    )
    path_resolution: float = Field(0.05, gt=0)


class StoreConfig(_Group):
    """Placing an object inside the opening."""

    place_depth: float = Field(0.06, ge=0, description="place point behind the board face")
    place_standoff: float = Field(0.12, ge=0, description="pre-place standoff along the hand")
    place_bearings_deg: tuple[float, ...] = (-30, -15, 0, 15, 30)
    store_max_candidates: int = Field(
        12, ge=1, description="place poses whose store streams are checked at most"
    )
    store_link_clearance: float = Field(
        0.01,
        ge=0,
        description="the store stream's links keep this far from the furniture the model knows",
    )


#: group field of PlannerConfig -> (its model, the prefix of its flat names)
_GROUPS: dict[str, tuple[type[_Group], str]] = {
    "handling": (HandlingConfig, ""),
    "repulsion": (RepulsionConfig, ""),
    "fallback": (FallbackConfig, "fallback_"),
    "initial_pose": (InitialPoseConfig, ""),
    "furniture": (FurnitureConfig, ""),
    "approach_motion": (ApproachConfig, ""),
    "storing": (StoreConfig, ""),
}
#: flat name -> (group, field in the group)
FLAT_NAMES: dict[str, tuple[str, str]] = {
    prefix + name: (group, name)
    for group, (model, prefix) in _GROUPS.items()
    for name in model.model_fields
}
#: the flat record's order (that of the single flat model of before the groups)
_FLAT_ORDER = (
    "n_steps c_mode error model_uncertainty lam K w_m w_r m_rule null_space use_m use_r "
    "use_limits follow initial "
    "clearance_min influence influence_board lookahead r_margin r_max tol_pos tol_rot track_tol "
    "track_tol_rot max_subiter damping singular_eps limit_buffer limit_gain carry_gain "
    "carry_lateral_gain posture_gain max_step board_thickness body_depth "
    "fallback_influence_board fallback_lookahead fallback_rollouts sweep_penalty "
    "carry_slip_weight carry_clear_weight carry_margin candidate_radii candidate_bearings_deg "
    "candidate_headings_deg max_ik_candidates max_rollouts pregrasp arm_clearance_min "
    "link_z_min approach_backoff approach store place_depth place_standoff place_bearings_deg "
    "store_max_candidates store_link_clearance path_resolution ik_iters"
).split()


class PlannerConfig(BaseModel):
    """Parameters of :class:`~imfurn.planning.planner.Planner`, in groups per stage.

    Baselines are configurations: ``null_space=False`` is the plain pseudo-inverse (hand
    tracking only); ``follow="taught"`` with ``initial="front"`` replays the instructed hand
    trajectory from a base pose straight in front of the grasp.  Flat keywords (``lam=...``)
    go to their group; flat attributes (``cfg.lam``) read it.
    """

    model_config = ConfigDict(extra="forbid")

    n_steps: int = Field(50, ge=1, le=MAX_STEPS, description="opening steps")
    c_mode: CMode = "fast"
    error: ErrorModel = Field(default_factory=ErrorModel)
    model_uncertainty: bool = Field(
        True,
        description="widen P(x_h) by the IM-model's own covariance (imfurn.planning.model_error)",
    )
    follow: Literal["model", "taught"] = "model"
    initial: Literal["manipulability", "front"] = "manipulability"
    clearance_min: float = Field(0.03, ge=0, description="required platform clearance")
    approach: bool = True
    store: bool = True
    ik_iters: int = Field(80, ge=1)
    handling: HandlingConfig = Field(default_factory=HandlingConfig)
    repulsion: RepulsionConfig = Field(default_factory=RepulsionConfig)
    fallback: FallbackConfig = Field(default_factory=FallbackConfig)
    initial_pose: InitialPoseConfig = Field(default_factory=InitialPoseConfig)
    furniture: FurnitureConfig = Field(default_factory=FurnitureConfig)
    approach_motion: ApproachConfig = Field(default_factory=ApproachConfig)
    storing: StoreConfig = Field(default_factory=StoreConfig)

    @model_validator(mode="before")
    @classmethod
    def _group_flat_keywords(cls, data: Any) -> Any:
        """Move flat keywords (``lam=...``) into their group (``handling={"lam": ...}``)."""
        if not isinstance(data, dict) or not any(k in FLAT_NAMES for k in data):
            return data
        out: dict[str, Any] = {}
        for key, value in data.items():
            if key in FLAT_NAMES:
                group, name = FLAT_NAMES[key]
                sub = out.setdefault(group, {})
                if isinstance(sub, BaseModel):
                    sub = out[group] = sub.model_dump()
                sub[name] = value
            elif key in _GROUPS and key in out:  # a group given beside its flat keywords
                given = value.model_dump() if isinstance(value, BaseModel) else dict(value)
                out[key] = {**given, **out[key]}
            else:
                out[key] = value
        return out

    def model_copy(self, *, update: dict[str, Any] | None = None, deep: bool = False) -> Any:
        """A copy with ``update`` applied; flat names (``{"carry_gain": 0.0}``) update their
        group."""
        if not update or not any(k in FLAT_NAMES for k in update):
            return super().model_copy(update=update, deep=deep)
        groups: dict[str, Any] = {}
        rest: dict[str, Any] = {}
        for key, value in update.items():
            if key in FLAT_NAMES:
                group, name = FLAT_NAMES[key]
                groups.setdefault(group, {})[name] = value
            else:
                rest[key] = value
        for group, changes in groups.items():
            rest[group] = getattr(self, group).model_copy(update=changes)
        return super().model_copy(update=rest, deep=deep)

    def flat(self) -> dict[str, Any]:
        """The parameters as one flat JSON record (the names of before the groups)."""
        dump = self.model_dump(mode="json")
        out: dict[str, Any] = {}
        for name in _FLAT_ORDER:
            group, field = FLAT_NAMES.get(name, ("", name))
            out[name] = dump[group][field] if group else dump[field]
        return out


def _flat_property(group: str, name: str) -> property:
    def get(self: PlannerConfig) -> Any:
        return getattr(getattr(self, group), name)

    def set_(self: PlannerConfig, value: Any) -> None:
        setattr(getattr(self, group), name, value)

    return property(get, set_, doc=f"``{group}.{name}``")


for _flat, (_group, _name) in FLAT_NAMES.items():
    setattr(PlannerConfig, _flat, _flat_property(_group, _name))
