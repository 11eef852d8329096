"""The ground service's settings: the ``[gcs]`` table of a mission file.

``infoswarm launch --config FILE`` reads it (``deploy/mission.example.toml``); the demo
builds it for its loopback network. Each default says where it came from.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator

from gcs.mission import MissionSettings
from gcs.planning import PlanSettings
from gcs.planning.settings import AllocationSettings, GridSettings
from gcs.supervision import SupervisionSettings
from gcs.target_feed import TargetSettings
from gcs.tracker import TrackerSettings
from gcs.tracking import FusionSettings, SensorSchedule
from infoswarm.config import deep_merge
from protocol.keys import check_name
from protocol.messages import GeodeticOrigin
from protocol.receive import ReceiveSettings
from protocol.zenoh_settings import ZenohMode, ZenohSettings

MissionName = Annotated[str, AfterValidator(check_name)]


class _Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


DEFAULT_ZENOH = ZenohSettings(
    mode=ZenohMode.CLIENT, connect=("tcp/127.0.0.1:7447",), lease_ms=3000
)
"""A client of the router on the ground station (``infoswarm router``). The 3 s lease:
a ground service that freezes is declared gone after it, not Zenoh's 10 s, so the
companions' ground-lost failsafe starts in time (docs/protocol.md, "Lease")."""


FLOWN_SLOT_SPACING_M = 3.1
"""The least distance between two slots of a flown plan, m (chosen): the companions'
separation zone at rest (d_sep 2.0 m + its 0.1 m buffer) plus twice the formation
tolerance (0.5 m), so that two UAVs, each within the tolerance of its slot, are outside
each other's zone. At the spec's 2.0 m the planner packs dense formations (24 UAVs and
more) at 2.05 m, inside the zone: the separation keeping and the formation law fight and the
formation never settles (offline simulator, `infoswarm simulate --plan`, lagged-velocity
vehicle, two start bearings: 24 and 48 UAVs at 2.0 m never within 0.5 m in 60 s, final
errors 0.4-2.9 m; at 3.1 m converged in 29-41 s, final 0.02-0.1 m), and the demo's 24 never
reached its formation. It costs 0.9 (24 UAVs) and 1.4 (48) of log det F; six UAVs are 5.9 m
apart either way. ``infoswarm plan`` (the paper's tables) keeps the spec's 2.0 m."""

FLOWN_PLAN = PlanSettings(
    grid=GridSettings(fov_margin_deg=5.0),
    allocation=AllocationSettings(d_sep_m=FLOWN_SLOT_SPACING_M),
)
"""The planner's settings as the ground service flies them (see ``GroundSettings.plan``)."""


class GroundSettings(_Settings):
    mission: MissionName = Field(default="default", description="keys live under root/mission")
    key_root: MissionName = "swarm"
    zenoh: ZenohSettings = DEFAULT_ZENOH
    receive: ReceiveSettings = ReceiveSettings()
    origin: GeodeticOrigin = Field(
        default=GeodeticOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0),
        description="mission origin of the shared ENU frame (default: PX4 SITL's home)",
    )
    phases: MissionSettings = MissionSettings()
    supervision: SupervisionSettings = SupervisionSettings()
    plan: PlanSettings = Field(
        default=FLOWN_PLAN,
        description="the planner's settings; unlike `infoswarm plan` (the paper's tables), a "
        "flown plan keeps the target 5 deg inside every sensor's vertical field of view "
        "(grid.fov_margin_deg): at pitch 0 a sensor on the edge loses the target with any "
        "altitude error (measured: the six UAVs saw it 10-56% of the time on the edge); "
        "and its slots are FLOWN_SLOT_SPACING_M = 3.1 m apart (allocation.d_sep_m), not the "
        "spec's 2.0, so that UAVs in their slots are outside each other's separation zone",
    )
    tracker: TrackerSettings = TrackerSettings()
    target: TargetSettings = TargetSettings()
    fusion: FusionSettings = FusionSettings()
    sensing: SensorSchedule = Field(
        default=SensorSchedule(), description="the fleet's sensor rates and detection "
        "probability, for the plan's predicted steady-state sigma (as the UAVs' detectors: "
        "the simulated ones default to the same)",
    )
    target_wait_s: float = Field(
        default=30.0, ge=0.0, le=3600.0, description="planning waits this long for a target "
        "estimate (a cue, a track) before the mission fails",
    )
    fly_draw: int | None = Field(
        default=None, ge=0, le=999, description="fly the k-th hemispherical random formation "
        "of the plan report instead of the recommended one (the flown comparison of the "
        "paper's task-level claim; None: the recommended formation)",
    )
    uav_position_sigma_m: float = Field(
        default=0.0, ge=0.0, le=100.0, description="the UAVs' own position error (1-sigma "
        "per axis) the prediction assumes; the fusion takes each detection's own",
    )
    loop_hz: float = Field(default=10.0, gt=0.0, le=100.0, description="mission loop rate")
    intake_hz: float = Field(
        default=50.0, ge=1.0, le=200.0,
        description="rate at which the ground drains every UAV's states (gcs.intake; chosen: "
        "the companions' control rate, so a state waits at most one of their periods)",
    )
    detection_gather_s: float = Field(
        default=0.002, ge=0.0, le=0.05,
        description="how long the ground lets a burst of detections come after its first "
        "before it takes them in together (gcs.intake.BurstIntake; chosen: about the spread "
        "of a host's reports after its round, 12 companions at ~150 us each; 0: each as it "
        "wakes the thread)",
    )
    swarm_hz: float = Field(
        default=10.0, gt=0.0, le=50.0,
        description="rate of the swarm picture (every UAV's newest state, for the companions' "
        "separation keeping; published from the mission loop, so at most loop_hz)",
    )
    ack_timeout_s: float = Field(
        default=5.0, gt=0.0, le=60.0, description="a command unacknowledged this long is "
        "reported (a companion's mode change may take 3 x 0.5 s of MAVLink retries)"
    )
    status_timeout_s: float = Field(
        default=3.0, gt=0.0, le=60.0, description="a UAV whose status is older is offline"
    )
    prior_horizon_s: float = Field(
        default=30.0, ge=0.0, le=600.0,
        description="the plan's prior F0 is the tracker's covariance predicted this far ahead: "
        "the swarm measures from its slots only once it has flown there (the demo's "
        "formation takes about 30 s to form); 0 plans with the covariance of now",
    )
    replan_distance_m: float | None = Field(
        default=None, gt=0.0,
        description="re-plan when the estimate is this far from the plan's target (None: "
        "never; the plan's slots are relative to the target, so it follows without one)",
    )

    @field_validator("plan", mode="before")
    @classmethod
    def _plan_over_flown_defaults(cls, value: object) -> object:
        """A partial ``[gcs.plan]`` table keeps the flown defaults (the FOV margin) for the
        keys it does not name, table by table."""
        if isinstance(value, dict):
            return deep_merge(FLOWN_PLAN.model_dump(), value)
        return value
