"""Settings of the mock vehicles, as pydantic models with units and ranges.

Each default names where it came from: a PX4 parameter (its default in PX4 v1.14-v1.15),
an ArduPilot constant, or a choice of this project (explained in docs/mock.md). Load them
with ``infoswarm.config.load_settings(MockSettings, path, overrides, section="mock")``.
"""

from __future__ import annotations

import ipaddress
from enum import StrEnum

from pydantic import BaseModel, ConfigDict, DirectoryPath, Field, field_validator

from infoswarm.fleetkeys import read_mavlink_key
from sim_bridge.mock.modes import Flavour
from sim_bridge.sensing.settings import SensingSettings


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Home(_Model):
    """A home point: where a vehicle boots, and its local NED origin."""

    lat: float = Field(ge=-90.0, le=90.0, title="latitude", description="deg, WGS84")
    lon: float = Field(ge=-180.0, le=180.0, title="longitude", description="deg, WGS84")
    alt: float = Field(
        ge=-500.0, le=9000.0, title="altitude", description="m, height of the ground there"
    )


class LossAction(StrEnum):
    """What PX4 does when the offboard setpoints stop (COM_OBL_RC_ACT, without RC)."""

    HOLD = "hold"
    LAND = "land"
    RTL = "rtl"


class FlightSettings(_Model):
    """What the autopilot's controllers do: limits, speeds and timeouts."""

    tau_s: float = Field(
        0.3, gt=0.0, le=5.0, description="s, velocity-loop lag time constant (project choice)"
    )
    v_xy_max: float = Field(12.0, gt=0.0, le=50.0, description="m/s, PX4 MPC_XY_VEL_MAX")
    v_up_max: float = Field(3.0, gt=0.0, le=20.0, description="m/s, PX4 MPC_Z_VEL_MAX_UP")
    v_down_max: float = Field(1.5, gt=0.0, le=20.0, description="m/s, PX4 MPC_Z_VEL_MAX_DN")
    a_max: float = Field(3.0, gt=0.0, le=30.0, description="m/s^2, PX4 MPC_ACC_HOR")
    yaw_rate_max_deg_s: float = Field(
        45.0, gt=0.0, le=720.0, description="deg/s, PX4 MPC_YAWRAUTO_MAX"
    )
    position_gain: float = Field(0.95, gt=0.0, le=10.0, description="1/s, PX4 MPC_XY_P")
    cruise_speed: float = Field(5.0, gt=0.0, le=50.0, description="m/s, PX4 MPC_XY_CRUISE")
    takeoff_altitude_m: float = Field(
        2.5, gt=0.0, le=500.0, description="m above home, PX4 MIS_TAKEOFF_ALT"
    )
    takeoff_speed: float = Field(1.5, gt=0.0, le=20.0, description="m/s, PX4 MPC_TKO_SPEED")
    land_speed: float = Field(0.7, gt=0.0, le=10.0, description="m/s, PX4 MPC_LAND_SPEED")
    rtl_altitude_m: float = Field(
        60.0, ge=0.0, le=1000.0, description="m above home, PX4 RTL_RETURN_ALT"
    )
    offboard_loss_timeout_s: float = Field(1.0, gt=0.0, le=60.0, description="s, PX4 COM_OF_LOSS_T")
    offboard_loss_action: LossAction = Field(
        LossAction.HOLD,
        description="what PX4 does when the setpoint stream stops: COM_OBL_RC_ACT's "
        "default (Position) falls back to Hold when there is no RC, as here",
    )
    offboard_entry_max_age_s: float = Field(
        0.5,
        gt=0.0,
        le=10.0,
        description="s, newest setpoint age that still counts as a stream when entering "
        "offboard (PX4 wants more than 2 Hz; project choice)",
    )
    offboard_entry_lead_s: float = Field(
        0.0,
        ge=0.0,
        le=30.0,
        description="s of unbroken setpoint stream the vehicle demands before it grants "
        "offboard (and, on the ArduPilot flavour, GUIDED); 0: a fresh setpoint is enough. "
        "PX4's own examples stream about 1 s first: set 1.0 to hold a companion to that "
        "(issue 12); a gap longer than offboard_entry_max_age_s restarts the stream",
    )
    guided_velocity_timeout_s: float = Field(
        3.0, gt=0.0, le=60.0, description="s, ArduCopter GUIDED_POSVEL_TIMEOUT_MS"
    )
    disarm_after_land_s: float = Field(
        2.0, ge=0.0, le=60.0, description="s, PX4 COM_DISARM_LAND (0: never)"
    )
    disarm_preflight_s: float = Field(
        10.0, ge=0.0, le=600.0, description="s armed on the ground unused, PX4 COM_DISARM_PRFLT"
    )


class EnvironmentSettings(_Model):
    """Wind and GPS error, both off by default so that tests are exact."""

    wind_ned: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="m/s, steady wind the velocity loop does not reject"
    )
    gust_std: float = Field(0.0, ge=0.0, le=20.0, description="m/s, gust strength per axis")
    gust_tau_s: float = Field(2.0, gt=0.0, le=600.0, description="s, gust correlation time")
    gps_std_h: float = Field(
        0.0, ge=0.0, le=50.0, description="m, horizontal position error (per axis)"
    )
    gps_std_v: float = Field(0.0, ge=0.0, le=50.0, description="m, vertical position error")
    gps_tau_s: float = Field(
        30.0, gt=0.0, le=3600.0, description="s, GPS error correlation time (project choice)"
    )

    @field_validator("wind_ned")
    @classmethod
    def _wind_bounded(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(abs(c) > 30.0 for c in v):
            raise ValueError("each wind component must be within +-30 m/s")
        return v


class BatterySettings(_Model):
    """A LiPo pack drained by a current that depends on what the vehicle does."""

    capacity_mah: float = Field(5000.0, gt=0.0, le=100000.0, description="mAh")
    cells: int = Field(4, ge=1, le=14, description="cells in series")
    idle_current_a: float = Field(0.5, ge=0.0, le=50.0, description="A while disarmed")
    armed_current_a: float = Field(3.0, ge=0.0, le=100.0, description="A armed on the ground")
    hover_current_a: float = Field(15.0, ge=0.0, le=300.0, description="A in flight")


class TelemetrySettings(_Model):
    """Default stream rates (Hz; 0 = off). SET_MESSAGE_INTERVAL changes them per vehicle."""

    heartbeat: float = Field(1.0, ge=0.0, le=100.0, description="Hz, as PX4")
    sys_status: float = Field(1.0, ge=0.0, le=100.0, description="Hz")
    extended_sys_state: float = Field(5.0, ge=0.0, le=100.0, description="Hz")
    attitude: float = Field(50.0, ge=0.0, le=250.0, description="Hz")
    local_position_ned: float = Field(50.0, ge=0.0, le=250.0, description="Hz")
    global_position_int: float = Field(50.0, ge=0.0, le=250.0, description="Hz")
    gps_raw_int: float = Field(5.0, ge=0.0, le=100.0, description="Hz")
    battery_status: float = Field(1.0, ge=0.0, le=100.0, description="Hz")
    home_position: float = Field(0.5, ge=0.0, le=100.0, description="Hz")


class SigningSettings(_Model):
    """MAVLink 2 signing. With a key, unsigned or wrongly signed packets are refused."""

    key_hex: str | None = Field(
        None, pattern="^[0-9a-fA-F]{64}$", description="32-byte secret key as 64 hex digits"
    )
    key_dir: DirectoryPath | None = Field(
        None, description="one key per vehicle: vehicle i uses <key_dir>/uav-<i>.key (a "
        "fleet's mavlink/ folder, `infoswarm keys`); takes precedence over key_hex",
    )
    link_id: int = Field(0, ge=0, le=255, description="link id of the vehicle's signatures")

    @property
    def key(self) -> bytes | None:
        return bytes.fromhex(self.key_hex) if self.key_hex else None

    def key_for(self, index: int) -> bytes | None:
        """Vehicle ``index``'s key: its own file in ``key_dir``, else the shared ``key_hex``."""
        if self.key_dir is not None:
            return read_mavlink_key(self.key_dir / f"uav-{index}.key")
        return self.key


class FaultSettings(_Model):
    """Link faults at start-up (the test harness changes them at run time)."""

    loss: float = Field(0.0, ge=0.0, le=1.0, description="probability a datagram is lost")
    delay_s: float = Field(0.0, ge=0.0, le=10.0, description="s added to every datagram")
    corrupt: float = Field(
        0.0, ge=0.0, le=1.0, description="probability a datagram gets one byte flipped"
    )


class MockSettings(_Model):
    """Everything ``infoswarm mock`` and :class:`MockFleet` take."""

    flavour: Flavour = Field(Flavour.PX4, description="px4 or ardupilot")
    flight: FlightSettings = FlightSettings()
    environment: EnvironmentSettings = EnvironmentSettings()
    battery: BatterySettings = BatterySettings()
    telemetry: TelemetrySettings = TelemetrySettings()
    signing: SigningSettings = SigningSettings()
    faults: FaultSettings = FaultSettings()
    physics_rate_hz: float = Field(
        50.0, ge=10.0, le=1000.0, description="Hz, vehicle step rate (= fastest stream)"
    )
    first_sysid: int = Field(1, ge=1, le=250, description="system id of vehicle 0, as PX4 SITL")
    host: str = Field("127.0.0.1", description="IPv4 address the vehicles bind and send to")
    bind_base_port: int = Field(
        0, ge=0, le=65535, description="vehicle i binds this + i (0: any free port)"
    )
    home: Home = Field(
        Home(lat=47.397742, lon=8.545594, alt=488.0), description="PX4 SITL's default home"
    )
    home_spacing_m: float = Field(
        5.0, ge=0.0, le=1000.0, description="m east between the homes of vehicles i and i+1"
    )
    home_alt_step_m: float = Field(
        0.5, ge=-100.0, le=100.0, description="m, ground height step from one home to the next"
    )
    home_per_row: int | None = Field(
        None, ge=1, le=256, description="homes per row (east); the next row home_spacing_m "
        "further south; None: one row (a large fleet in one row is a long walk to the target)",
    )
    sensing: SensingSettings = Field(
        SensingSettings(),
        description="the simulated sensors, when vehicles carry them (infoswarm mock --sensors)",
    )

    @field_validator("host")
    @classmethod
    def _ipv4(cls, v: str) -> str:
        try:
            ipaddress.IPv4Address(v)
        except ValueError as exc:
            raise ValueError("must be an IPv4 address such as 127.0.0.1") from exc
        return v
