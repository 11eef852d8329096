"""The companion's settings: one pydantic model, loaded by ``infoswarm.config.load_settings``.

Units are in the field names (``_s``, ``_m``, ``_hz``, ``_m_s``, ``_deg``); each default
says where it came from. The file's ``[companion]`` table (``deploy/companion.example.toml``)
and ``--set key=value`` overrides fill it.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, FilePath, field_validator

from companion.control import ControlSettings
from companion.modekeeping import ModeKeepingSettings
from companion.runtime import ONE_WORKER
from infoswarm.domain.plan import Sensor
from protocol.detection_rules import DetectionLimits
from protocol.keys import check_name
from protocol.receive import ReceiveSettings
from protocol.zenoh_settings import ZenohMode, ZenohSettings


class _Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Flavour(StrEnum):
    PX4 = "px4"  # offboard mode
    ARDUPILOT = "ardupilot"  # Copter, GUIDED mode


class GroundLostAction(StrEnum):
    LAND = "land"
    RETURN = "return"


class ReturnFlight(StrEnum):
    FORMATION = "formation"  # home by the formation law, then land (companion.landing)
    AUTOPILOT = "autopilot"  # the autopilot's own return (PX4 RTL, ArduPilot RTL)


class LinkRegainedAction(StrEnum):
    HOLD = "hold"  # hand the vehicle to the autopilot's hold; the operator restarts
    LAND = "land"
    RESUME = "resume"  # re-enter the formation if that is what the link loss interrupted


class MavlinkSettings(_Settings):
    url: str = Field(
        default="udpin:0.0.0.0:14540",  # PX4 SITL's offboard API port for vehicle 0
        min_length=1,
        description="pymavlink connection string: udpin:HOST:PORT, udpout:, tcp:, /dev/tty..",
    )
    flavour: Flavour = Flavour.PX4
    baud: int = Field(default=921600, gt=0, description="serial links only")
    source_system: int = Field(default=255, ge=1, le=255, description="our MAVLink system id")
    source_component: int = Field(
        default=191, ge=1, le=255, description="MAV_COMP_ID_ONBOARD_COMPUTER"
    )
    target_system: int | None = Field(
        default=None, ge=1, le=255, description="the autopilot's id (None: the first heard)"
    )
    command_timeout_s: float = Field(
        default=0.5, gt=0.0, le=10.0, description="wait for one COMMAND_ACK (MAVSDK: 0.5 s)"
    )
    command_attempts: int = Field(default=3, ge=1, le=10, description="sends per command")
    heartbeat_period_s: float = Field(
        default=1.0, gt=0.0, le=5.0, description="our HEARTBEAT (MAVLink: 1 Hz)"
    )
    signing_key_file: FilePath | None = Field(
        default=None,
        description="MAVLink 2 signing key of this UAV (64 hex digits, `infoswarm keys`): "
        "sign everything sent, accept only correctly signed frames (None: unsigned link)",
    )
    signing_link_id: int = Field(
        default=0, ge=0, le=255, description="link id in our signatures (MAVLink signing)"
    )
    offboard_prestream_s: float = Field(
        default=0.5,
        ge=0.0,
        le=5.0,
        description="setpoints streamed before asking for offboard (PX4 needs > 2 Hz first)",
    )


class OriginSettings(_Settings):
    """The mission origin, (0, 0, 0) of the shared ENU frame; defaults: PX4 SITL's home."""

    lat_deg: float = Field(default=47.397742, ge=-90.0, le=90.0)
    lon_deg: float = Field(default=8.545594, ge=-180.0, le=180.0)
    alt_m: float = Field(default=488.0, ge=-500.0, le=9000.0, description="AMSL")


class RateSettings(_Settings):
    """The control rate is the controller's own ``control.rate_hz`` (spec: 50 Hz)."""

    status_hz: float = Field(default=2.0, ge=0.2, le=10.0, description="status (issue: 1-2 Hz)")
    beacon_hz: float = Field(
        default=10.0, ge=0.0, le=50.0,
        description="while the ground service is gone, this UAV's state to every companion "
        "at this rate, Hz (chosen: the ground's swarm picture, [gcs] swarm_hz 10, which goes "
        "with the ground; companion.neighbours); 0: none (a radio that cannot carry them: "
        "without the ground a UAV then hears only its graph neighbours)",
    )


class LimitSettings(_Settings):
    max_speed_m_s: float = Field(default=5.0, gt=0.0, le=30.0, description="spec: 5 m/s")
    max_climb_m_s: float = Field(default=3.0, gt=0.0, le=10.0, description="PX4 MPC_Z_VEL_MAX_UP")
    max_descent_m_s: float = Field(
        default=1.5, gt=0.0, le=10.0, description="PX4 MPC_Z_VEL_MAX_DN"
    )
    takeoff_altitude_m: float = Field(
        default=5.0, ge=1.0, le=100.0, description="above home, when a command gives none"
    )
    station_gain_per_s: float = Field(
        default=1.0, gt=0.0, le=10.0, description="keep-station velocity per metre of drift"
    )


class GeofenceSettings(_Settings):
    """A cylinder about the mission origin that setpoints may not leave."""

    enabled: bool = True
    radius_m: float = Field(default=300.0, gt=0.0, description="horizontal, about the origin")
    floor_m: float = Field(default=1.0, description="lowest z (ENU, above the origin)")
    ceiling_m: float = Field(default=120.0, description="highest z; 120 m: a common legal cap")
    lookahead_s: float = Field(
        default=1.0, gt=0.0, le=10.0,
        description="speed toward a boundary is at most (distance to it) / lookahead",
    )


class FailsafeSettings(_Settings):
    target_fresh_s: float = Field(
        default=0.5, gt=0.0, le=10.0, description="older estimates are extrapolated"
    )
    target_extrapolate_s: float = Field(
        default=3.0, ge=0.0, le=60.0, description="how long to fly on an extrapolation, then hold"
    )
    ground_keep_station_s: float = Field(default=5.0, ge=0.0, le=600.0)
    ground_hold_s: float = Field(default=30.0, ge=0.0, le=3600.0)
    ground_final_action: GroundLostAction = GroundLostAction.LAND
    neighbour_stale_s: float = Field(
        default=0.5, gt=0.0, le=10.0, description="25 periods at 50 Hz"
    )
    position_stale_s: float = Field(
        default=0.5, gt=0.0, le=10.0,
        description="own position (GLOBAL_POSITION_INT) older than this: brake, then hold",
    )
    link_lost_s: float = Field(
        default=1.5, gt=0.0, le=30.0, description="autopilot unheard; heartbeats come at 1 Hz"
    )
    link_regained_action: LinkRegainedAction = LinkRegainedAction.HOLD
    mode_change_grace_s: float = Field(
        default=1.5, gt=0.0, le=10.0,
        description="after a mode change we asked for, a lagging heartbeat's old mode is not "
        "a takeover",
    )
    autopilot_offboard_timeout_s: float = Field(
        default=1.0, gt=0.0, le=30.0,
        description="the autopilot's own setpoint timeout (PX4 COM_OF_LOSS_T, 1 s; ArduPilot "
        "Copter's GUID_TIMEOUT, 3 s): after a stall of our stream this long, a stop mode "
        "(Hold, Land, Return) is its failsafe, not a pilot's hand; and a silent UAV is kept "
        "clear of as far as its last velocity flies it this long (companion.control.silent)",
    )
    land_column_m: float = Field(
        default=2.0, gt=0.0, le=50.0,
        description="a land (the operator's, an abort, a failsafe's) is not flown straight "
        "down onto a UAV heard below that is closer than this across, nor a return straight "
        "up into a UAV heard above that close: the UAV holds instead and says which "
        "one, m (chosen: d_sep, as the ground's [gcs.phases.landing] stacked_m; "
        "companion.control.column)",
    )
    column_clearance_m: float = Field(
        default=4.0, gt=0.0, le=50.0,
        description="with the ground service gone, a UAV whose land or return is blocked "
        "flies to the nearest column at least this far across from every UAV it hears, and "
        "lands or returns from there, m (chosen: the ground's [gcs.phases.landing] "
        "clearance_m, 2 d_sep; companion.control.column.clear_column)",
    )
    column_relocations: int = Field(
        default=3, ge=0, le=20,
        description="how many times a UAV whose land or return is blocked moves to a clear "
        "column on its own (ground service gone) before it holds for the operator (0: never)",
    )
    return_flight: ReturnFlight = Field(
        default=ReturnFlight.FORMATION,
        description="how a return (the operator's, the ground-lost failsafe's) flies home: "
        "'formation', by the formation law with its separation keeping to "
        "return_altitude_m over the launch point, then a land there, checked; or "
        "'autopilot', its own RTL (PX4, ArduPilot: every UAV climbs to one return altitude "
        "and flies straight home, so a swarm's paths converge on the homes; docs/mission.md)",
    )
    return_altitude_m: float = Field(
        default=5.0, ge=1.0, le=120.0,
        description="a 'formation' return flies to this height over its launch point (where "
        "the UAV last stood on the ground) before it lands, m (chosen: the mission's "
        "take-off altitude, [gcs.phases] takeoff_altitude_m, where the swarm stood over its "
        "launch points before the formation)",
    )
    offboard_loss_window_s: float = Field(
        default=3.0, gt=0.0, le=30.0,
        description="a stop mode seen this long after such a stall is still put down to it "
        "(the heartbeat that reports the mode comes at 1 Hz, after the grace)",
    )


class DetectionSettings(_Settings):
    """The sensor seam (``[companion.detections]``, docs/perception.md): a local detector
    sends its measurements as UDP JSON to ``127.0.0.1:udp_port``; the companion publishes
    each with its pose at the exposure time. Off by default (a UAV without a detector)."""

    enabled: bool = Field(default=False, description="listen for the local detector")
    udp_port: int = Field(
        default=15000, ge=0, le=65535,
        description="local detector's UDP port on 127.0.0.1 (project choice; 0: any free "
        "port, for tests; several companions on one machine: one port each)",
    )
    max_datagram_bytes: int = Field(
        default=1024, ge=256, le=65507,
        description="larger datagrams are dropped unparsed, bytes (one is ~200 bytes)",
    )
    max_per_tick: int = Field(
        default=64, ge=1, le=4096,
        description="datagrams read per control tick at most (3200/s at 50 Hz; the rest wait)",
    )
    position_sigma_m: float = Field(
        default=0.0, ge=0.0, le=100.0,
        description="1-sigma of the UAV's own position per axis, m, stated with each "
        "detection (the autopilot's accuracy; 0: the mock's GPS error is off by default)",
    )
    pose_history_s: float = Field(
        default=2.0, gt=0.0, le=60.0, description="own fixes kept for the exposure's pose, s"
    )
    max_pose_gap_s: float = Field(
        default=0.2, gt=0.0, le=5.0,
        description="no pose is interpolated across a telemetry gap longer than this, s "
        "(10 fixes at 50 Hz)",
    )
    pose_wait_s: float = Field(
        default=0.25, ge=0.0, le=5.0,
        description="a measurement newer than the newest fix waits this long for the next, s",
    )
    max_age_s: float = Field(
        default=0.2, gt=0.0, le=60.0,
        description="older exposures are dropped, s: the ground's reorder window (the spec's "
        "0.2 s; widen the two together), past which the fusion drops a detection as late; "
        "what a stalled loop would publish at once on waking only loads the ground",
    )
    max_ahead_s: float = Field(
        default=0.05, ge=0.0, le=5.0,
        description="an exposure this far after the companion's clock is dropped, s (the "
        "detector shares the aircraft's clock)",
    )
    limits: DetectionLimits = Field(
        default=DetectionLimits(),
        description="plausibility: image size and LiDAR limits (the spec's sensors)",
    )


MissionName = Annotated[str, AfterValidator(check_name)]

DEFAULT_ZENOH = ZenohSettings(mode=ZenohMode.CLIENT, connect=("tcp/127.0.0.1:7447",))
"""A client of a router on this machine (``infoswarm router``); a fleet sets its address."""


COMPANION_CONTROL = ControlSettings(
    vehicle_lag_s=0.3, separation_reaction_s=0.6, separation_buffer_m=0.5
)
"""The controller as a companion runs it: its setpoints go to an autopilot whose velocity
follows them with a lag (0.3 s: the mock vehicle's tau_s; PX4 multicopters are of that
order), which the law inverts. The law's own default, 0, is the paper's double integrator:
on a lagged vehicle it is sluggish, and integrating from the previous setpoint instead is
unstable when k2 < lag * kp (Routh: lag s^3 + s^2 + k2 s + kp). The separation zone's
reaction time is the law's 0.3 s plus that lag (a neighbour's state is a network hop old
and the vehicle answers a setpoint a lag late), and its buffer outside d_sep is 0.5 m
rather than the simulator's 0.1 m: pairs settle at the zone's edge (2.09 m in the demo
with 0.1 m), and a real GNSS fix is off by that much. A ``[companion.control]`` table
changes only the keys it names."""


class CompanionSettings(_Settings):
    uav_id: int = Field(ge=0, le=255, description="this UAV's id in the plan (protocol: 0..255)")
    sensor: Sensor
    mission: MissionName = Field(default="default", description="keys live under root/mission")
    key_root: MissionName = "swarm"
    zenoh: ZenohSettings = DEFAULT_ZENOH
    receive: ReceiveSettings = ReceiveSettings()
    control: ControlSettings = COMPANION_CONTROL
    mavlink: MavlinkSettings = MavlinkSettings()
    origin: OriginSettings = OriginSettings()
    rates: RateSettings = RateSettings()
    limits: LimitSettings = LimitSettings()
    geofence: GeofenceSettings = GeofenceSettings()
    failsafe: FailsafeSettings = FailsafeSettings()
    mode_keeping: ModeKeepingSettings = ModeKeepingSettings()
    detections: DetectionSettings = DetectionSettings()
    zenoh_runtime: str | None = Field(
        default=ONE_WORKER, min_length=1, max_length=1000,
        description="Zenoh's runtimes for the companion process (ZENOH_RUNTIME, RON), set "
        "unless the environment sets it (ZENOH_RUNTIME='(app: (worker_threads: 1))' gives "
        "Zenoh's defaults); companion.runtime",
    )

    @field_validator("control", mode="before")
    @classmethod
    def _control_over_companion_defaults(cls, value: object) -> object:
        """A partial ``[companion.control]`` table keeps the companion's defaults (the
        vehicle lag above all) for the keys it does not name."""
        if isinstance(value, dict):
            return {**COMPANION_CONTROL.model_dump(), **value}
        return value
