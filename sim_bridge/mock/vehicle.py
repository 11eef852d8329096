"""The mock vehicle itself: a multicopter's flight modes and physics, with no I/O and no clock.

A :class:`Vehicle` is driven by two kinds of calls:

- commands (:meth:`Vehicle.arm`, :meth:`Vehicle.set_mode`, :meth:`Vehicle.takeoff`, ...) that
  return the ``MAV_RESULT`` the autopilot would answer, and :meth:`Vehicle.setpoint`, which
  records an external setpoint;
- :meth:`Vehicle.step`, which advances the vehicle's own time by ``dt`` seconds: it checks
  the timeouts (offboard loss, ArduPilot's velocity timeout, auto-disarm), turns the mode
  into a velocity command, and flies it with :func:`sim_bridge.physics.lagged_velocity_step`.

Everything happens at the vehicle's time ``Vehicle.time`` (seconds since boot); the caller
owns the clock. State is in the local NED frame of the vehicle's home (north, east, down;
the ground is the plane ``down = 0``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum, IntEnum

import numpy as np
import numpy.typing as npt

from sim_bridge.mock.enums import MavResult, MavSeverity
from sim_bridge.mock.environment import Battery, GaussMarkov
from sim_bridge.mock.modes import Flavour, Mode, rules_for
from sim_bridge.mock.settings import FlightSettings, Home, LossAction, MockSettings
from sim_bridge.physics import (
    Limits,
    double_integrator_step,
    lagged_velocity_step,
    yaw_step,
)

Array = npt.NDArray[np.float64]

GRAVITY = 9.80665  # m/s^2
ACCEPTED = MavResult.ACCEPTED
DENIED = MavResult.DENIED
FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arm/disarm
TAKEOFF_ACCEPTANCE_M = 0.2  # altitude error at which a takeoff counts as done
RTL_ACCEPTANCE_M = 0.5  # horizontal distance to home at which RTL starts descending
LAND_SLOW_ALT1_M = 10.0  # PX4 MPC_LAND_ALT1: below this the descent slows down
LAND_SLOW_ALT2_M = 5.0  # PX4 MPC_LAND_ALT2: below this it descends at MPC_LAND_SPEED


_LOSS_MODES = {LossAction.HOLD: Mode.HOLD, LossAction.LAND: Mode.LAND, LossAction.RTL: Mode.RTL}


class LandedState(IntEnum):
    """EXTENDED_SYS_STATE.landed_state (MAV_LANDED_STATE)."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class RtlPhase(Enum):
    CLIMB = "climb"
    RETURN = "return"
    DESCEND = "descend"


@dataclass(frozen=True)
class Setpoint:
    """An external setpoint in the local NED frame; NaN marks an axis that is not set.

    ``position`` and ``velocity`` are 3-vectors (m, m/s); ``yaw`` (rad, from north) and
    ``yaw_rate`` (rad/s) are ``None`` when not set. ``body``: the vectors are in the
    vehicle's heading frame (forward, right, down) and are turned when received;
    ``offset``: the position is relative to the vehicle's position when received.
    """

    position: Array
    velocity: Array
    yaw: float | None = None
    yaw_rate: float | None = None
    body: bool = False
    offset: bool = False

    @property
    def has_position(self) -> bool:
        return bool(np.any(np.isfinite(self.position)))


@dataclass(frozen=True)
class Event:
    """Something an operator would want to see in the vehicle's log (and as STATUSTEXT)."""

    time: float
    what: str
    detail: str = ""
    severity: MavSeverity = MavSeverity.INFO

    @property
    def text(self) -> str:
        """One line for STATUSTEXT: a mode change is its detail ("A -> B (why)")."""
        if self.what == "mode" or not self.detail:
            return self.detail or self.what
        return f"{self.what}: {self.detail}"


@dataclass
class _Guidance:
    """What the vehicle flies towards in the autopilot's own modes."""

    hold: Array = field(default_factory=lambda: np.zeros(3))  # NED hold point
    hold_yaw: float = 0.0
    takeoff_down: float = -2.5  # NED down coordinate of the takeoff altitude
    rtl_phase: RtlPhase = RtlPhase.CLIMB
    rtl_down: float = -60.0


class Vehicle:
    """One simulated multicopter; see the module docstring."""

    def __init__(
        self, settings: MockSettings, home: Home, rng: np.random.Generator, sysid: int = 1
    ) -> None:
        self.settings = settings
        self.flight = settings.flight
        self.rules = rules_for(settings.flavour)
        self.home = home
        self.sysid = sysid
        self.time = 0.0
        self.position = np.zeros(3)
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self.yaw = 0.0
        self.yaw_rate = 0.0
        self.armed = False
        self.landed = True
        self.mode = self.rules.initial_mode
        self.events: deque[Event] = deque(maxlen=512)
        self.event_count = 0  # events ever logged (the deque keeps the newest 512)
        self.battery = Battery(settings.battery)
        env = settings.environment
        self._gust = GaussMarkov(np.full(3, env.gust_std), env.gust_tau_s, rng)
        self._gps_error = GaussMarkov(
            np.array([env.gps_std_h, env.gps_std_h, env.gps_std_v]), env.gps_tau_s, rng
        )
        self._wind = np.asarray(env.wind_ned, dtype=np.float64)
        self._limits = _limits(self.flight)
        self._guide = _Guidance()
        self._setpoint: Setpoint | None = None
        self._setpoint_time = -math.inf
        self._stream_start = -math.inf  # when the current unbroken setpoint stream began
        self._guided_target: Setpoint | None = None  # ArduPilot GUIDED: what it follows
        self._guided_target_time = -math.inf
        self._flew_since_arming = False
        self._landed_time = 0.0

    # ---------------------------------------------------------------- what it reports

    @property
    def estimated_position(self) -> Array:
        """The position the autopilot believes: the truth plus the GPS error."""
        return self.position + self._gps_error.value

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            return LandedState.ON_GROUND
        if self.mode is Mode.TAKEOFF:
            return LandedState.TAKEOFF
        if self.mode is Mode.LAND or (
            self.mode is Mode.RTL and self._guide.rtl_phase is RtlPhase.DESCEND
        ):
            return LandedState.LANDING
        return LandedState.IN_AIR

    @property
    def mode_name(self) -> str:
        return self.rules.mode_name(self.mode)

    def note(self, what: str, detail: str = "", severity: MavSeverity = MavSeverity.INFO) -> None:
        """Log an event from outside the state machine (it also goes out as STATUSTEXT)."""
        self._log(what, detail, severity)

    def update_flight(self, flight: FlightSettings) -> None:
        """New flight settings (a PARAM_SET), in force from the next step."""
        self.flight = flight
        self._limits = _limits(flight)

    def setpoint_age(self) -> float:
        """Seconds since the newest external setpoint (inf if none ever came)."""
        return self.time - self._setpoint_time

    # ---------------------------------------------------------------- commands

    def arm(self, force: bool = False) -> MavResult:
        """MAV_CMD_COMPONENT_ARM_DISARM with param1 = 1."""
        if self.armed:
            return ACCEPTED
        if not self.landed and not force:
            return self._refuse("arm", "in the air (force to re-arm)")
        if self.mode is Mode.OFFBOARD and not self._stream_fresh():
            return self._refuse("arm", "offboard without a setpoint stream")
        if self.rules.flavour is Flavour.ARDUPILOT and self.mode in (Mode.RTL, Mode.LAND):
            return self._refuse("arm", f"mode {self.mode_name} is not armable")
        self.armed = True
        self._flew_since_arming = not self.landed
        self._landed_time = self.time
        self._hold_here()
        self._log("armed", "forced" if force else "")
        return ACCEPTED

    def disarm(self, force: bool = False) -> MavResult:
        """MAV_CMD_COMPONENT_ARM_DISARM with param1 = 0; in the air only when forced."""
        if not self.armed:
            return ACCEPTED
        if not self.landed and not force:
            return self._refuse("disarm", "in the air (force to kill)")
        self._disarm("forced in the air" if not self.landed else "command")
        return ACCEPTED

    def set_mode(self, mode: Mode) -> MavResult:
        """A mode change (MAV_CMD_DO_SET_MODE, SET_MODE, or a mode's own command)."""
        if mode not in self.rules.modes or (mode is Mode.TAKEOFF and self._is_ardupilot):
            return DENIED
        if mode is self.mode or (mode is Mode.GUIDED and self.mode is Mode.TAKEOFF):
            return ACCEPTED  # ArduPilot's takeoff runs inside GUIDED: nothing changes
        if mode is Mode.OFFBOARD and not self._stream_fresh():
            return self._refuse("offboard", "no setpoint stream")
        streamed_mode = mode is Mode.OFFBOARD or (mode is Mode.GUIDED and not self.landed)
        if streamed_mode and not self._stream_long_enough():  # GUIDED take-off needs none
            lead = self.flight.offboard_entry_lead_s
            streamed = max(0.0, self.time - self._stream_start) if self._stream_fresh() else 0.0
            return self._refuse(mode.value, f"setpoints streamed {streamed:.2f} s, "
                                f"{lead:.2f} s wanted first")
        if mode is Mode.TAKEOFF:
            return self.takeoff(None)
        self._enter(mode, "command")
        return ACCEPTED

    def takeoff(self, altitude: float | None) -> MavResult:
        """MAV_CMD_NAV_TAKEOFF to ``altitude`` m above home (None: the default altitude).

        PX4 switches to its takeoff mode whether armed or not (the climb starts once
        armed); ArduPilot takes off only from the ground, armed, in GUIDED.
        """
        if altitude is None:
            altitude = self.flight.takeoff_altitude_m
        if not (math.isfinite(altitude) and 0.0 < altitude <= 10000.0):
            return DENIED
        if self._is_ardupilot:
            if self.mode is not Mode.GUIDED:
                return self._refuse("takeoff", "not in GUIDED")
            if not self.armed:
                return self._refuse("takeoff", "not armed")
            if not self.landed:
                return self._refuse("takeoff", "already flying")
        self._guide.hold = self.position.copy()
        self._guide.hold_yaw = self.yaw
        self._guide.takeoff_down = -altitude
        self._enter(Mode.TAKEOFF, f"to {altitude:.1f} m")
        return ACCEPTED

    def land(self) -> MavResult:
        return self.set_mode(Mode.LAND)

    def return_to_launch(self) -> MavResult:
        return self.set_mode(Mode.RTL)

    def hold(self) -> MavResult:
        return self.set_mode(Mode.HOLD)

    def setpoint(self, sp: Setpoint) -> None:
        """Record an external setpoint (SET_POSITION_TARGET_LOCAL_NED), already validated.

        PX4 follows it only in OFFBOARD, but every setpoint keeps the stream alive, so
        that offboard can be entered. ArduPilot follows it only in GUIDED.
        """
        if sp.body or sp.offset:
            position, velocity = sp.position, sp.velocity
            if sp.body:
                position, velocity = _turn(position, self.yaw), _turn(velocity, self.yaw)
            if sp.offset:
                position = position + self.position
            sp = Setpoint(position=position, velocity=velocity, yaw=sp.yaw, yaw_rate=sp.yaw_rate)
        if not self._stream_fresh():
            self._stream_start = self.time  # the stream (re)starts with this setpoint
        self._setpoint = sp
        self._setpoint_time = self.time
        if self._is_ardupilot and self.mode is Mode.GUIDED:
            self._guided_target = sp
            self._guided_target_time = self.time

    # ---------------------------------------------------------------- time

    def step(self, dt: float) -> None:
        """Advance the vehicle by ``dt`` seconds (:func:`step_all` steps many at once)."""
        step_all([self], dt)

    # ---------------------------------------------------------------- internals

    @property
    def _is_ardupilot(self) -> bool:
        return self.rules.flavour is Flavour.ARDUPILOT

    def _log(self, what: str, detail: str = "", severity: MavSeverity = MavSeverity.INFO) -> None:
        self.events.append(Event(self.time, what, detail, severity))
        self.event_count += 1

    def _refuse(self, what: str, why: str) -> MavResult:
        self._log(f"{what} refused", why, MavSeverity.WARNING)
        return self.rules.refused

    def _stream_fresh(self) -> bool:
        return self.setpoint_age() <= self.flight.offboard_entry_max_age_s

    def _stream_long_enough(self) -> bool:
        lead = self.flight.offboard_entry_lead_s
        return lead <= 0.0 or (self._stream_fresh() and self.time - self._stream_start >= lead)

    def _hold_here(self) -> None:
        self._guide.hold = self.position.copy()
        self._guide.hold_yaw = self.yaw

    def _enter(self, mode: Mode, why: str, severity: MavSeverity = MavSeverity.INFO) -> None:
        previous = self.mode
        self.mode = mode
        if mode in (Mode.HOLD, Mode.MANUAL, Mode.LAND, Mode.GUIDED):
            self._hold_here()
        if mode is Mode.GUIDED:
            self._guided_target = None
        if mode is Mode.RTL:
            self._hold_here()
            self._guide.rtl_phase = RtlPhase.CLIMB
            self._guide.rtl_down = min(self.position[2], -self.flight.rtl_altitude_m)
            if self.landed:
                self._guide.rtl_phase = RtlPhase.DESCEND
        detail = f"{self.rules.mode_name(previous)} -> {self.mode_name} ({why})"
        self._log("mode", detail, severity)

    def _disarm(self, why: str) -> None:
        self.armed = False
        self._log("disarmed", why)

    def _supervise(self) -> None:
        """Timeouts: offboard loss, ArduPilot's velocity timeout, auto-disarm."""
        f = self.flight
        if self.mode is Mode.OFFBOARD and self.setpoint_age() > f.offboard_loss_timeout_s:
            fallback = _LOSS_MODES[f.offboard_loss_action]
            self._enter(fallback, "offboard setpoints lost", MavSeverity.CRITICAL)
        target = self._guided_target
        if (
            self.mode is Mode.GUIDED
            and target is not None
            and not target.has_position
            and self.time - self._guided_target_time > f.guided_velocity_timeout_s
        ):
            self._guided_target = None
            self._hold_here()
            self._log("guided velocity timeout", "stopping", MavSeverity.WARNING)
        if self.armed and self.landed:
            wait = f.disarm_after_land_s if self._flew_since_arming else f.disarm_preflight_s
            if wait > 0 and self.time - self._landed_time >= wait:
                self._disarm("landed" if self._flew_since_arming else "not taken off")

    def _toward(self, target: Array, speed_xy: float, up: float, down: float) -> Array:
        """Saturated proportional guidance toward a NED point."""
        k = self.flight.position_gain
        p = self.position
        vn, ve = k * (target[0] - p[0]), k * (target[1] - p[1])
        scale = min(1.0, speed_xy / max(math.hypot(vn, ve), 1e-300))
        vd = min(max(k * (target[2] - p[2]), -up), down)
        return np.array([vn * scale, ve * scale, vd])

    def _descent_speed(self) -> float:
        """PX4's landing profile: fast high up, MPC_LAND_SPEED near the ground."""
        f = self.flight
        height = -float(self.position[2])
        fast = max(f.v_down_max, f.land_speed)
        if height >= LAND_SLOW_ALT1_M:
            return fast
        if height <= LAND_SLOW_ALT2_M:
            return f.land_speed
        frac = (height - LAND_SLOW_ALT2_M) / (LAND_SLOW_ALT1_M - LAND_SLOW_ALT2_M)
        return f.land_speed + frac * (fast - f.land_speed)

    def _command(self) -> tuple[Array, float | None, float | None]:
        """The velocity command and yaw target (or yaw rate) of the current mode."""
        f, g = self.flight, self._guide
        mode = self.mode
        if mode is Mode.OFFBOARD and self._setpoint is not None:
            return self._follow(self._setpoint)
        if mode is Mode.GUIDED and self._guided_target is not None:
            return self._follow(self._guided_target)
        if mode is Mode.TAKEOFF:
            target = np.array([g.hold[0], g.hold[1], g.takeoff_down])
            v = self._toward(target, f.cruise_speed, f.takeoff_speed, f.v_down_max)
            return v, g.hold_yaw, None
        if mode is Mode.LAND:
            v = self._toward(g.hold, f.cruise_speed, f.v_up_max, f.v_down_max)
            v[2] = self._descent_speed()
            return v, g.hold_yaw, None
        if mode is Mode.RTL:
            return self._rtl_command(), g.hold_yaw, None
        return self._toward(g.hold, f.cruise_speed, f.v_up_max, f.v_down_max), g.hold_yaw, None

    def _rtl_command(self) -> Array:
        f, g = self.flight, self._guide
        p = self.position
        if g.rtl_phase is RtlPhase.CLIMB:
            if p[2] - g.rtl_down <= TAKEOFF_ACCEPTANCE_M:
                g.rtl_phase = RtlPhase.RETURN
            else:
                target = np.array([g.hold[0], g.hold[1], g.rtl_down])
                return self._toward(target, f.cruise_speed, f.v_up_max, f.v_down_max)
        if g.rtl_phase is RtlPhase.RETURN:
            if math.hypot(p[0], p[1]) <= RTL_ACCEPTANCE_M:
                g.rtl_phase = RtlPhase.DESCEND
                g.hold = np.array([0.0, 0.0, 0.0])
            else:
                target = np.array([0.0, 0.0, g.rtl_down])
                return self._toward(target, f.cruise_speed, f.v_up_max, f.v_down_max)
        v = self._toward(np.zeros(3), f.cruise_speed, f.v_up_max, f.v_down_max)
        v[2] = self._descent_speed()
        return v

    def _follow(self, sp: Setpoint) -> tuple[Array, float | None, float | None]:
        """Per axis: position (with the velocity as feed-forward), else velocity, else stop."""
        f = self.flight
        v = [0.0, 0.0, 0.0]
        for axis in range(3):
            target, feed = float(sp.position[axis]), float(sp.velocity[axis])
            value = feed if math.isfinite(feed) else 0.0
            if math.isfinite(target):
                value += f.position_gain * (target - float(self.position[axis]))
            v[axis] = value
        scale = min(1.0, f.v_xy_max / max(math.hypot(v[0], v[1]), 1e-300))
        v_cmd = np.array([v[0] * scale, v[1] * scale, min(max(v[2], -f.v_up_max), f.v_down_max)])
        if sp.yaw_rate is not None and sp.yaw is None:
            return v_cmd, None, sp.yaw_rate
        return v_cmd, sp.yaw if sp.yaw is not None else self.yaw, None

    def _finish_step(self, dt: float, old_yaw: float) -> None:
        self.yaw_rate = _wrap(self.yaw - old_yaw) / dt
        self._after_move()
        self.battery.step(dt, self.armed, not self.landed and self.armed)
        self._gust.step(dt)
        self._gps_error.step(dt)

    def _after_move(self) -> None:
        """The ground, the landed flag and the mode transitions that follow from moving."""
        was_landed = self.landed
        if self.position[2] >= 0.0:
            if self.position[2] > 0.0 or self.velocity[2] > 0.0:
                self.velocity = np.zeros(3)  # touchdown: the ground stops it
                self.acceleration = np.zeros(3)
            self.position[2] = 0.0
            self.landed = True
        else:
            self.landed = False
        if self.landed and not was_landed:
            self._landed_time = self.time
            self._log("landed")
            if self.mode is Mode.TAKEOFF:
                self._enter(Mode.HOLD if not self._is_ardupilot else Mode.GUIDED, "landed")
        if not self.landed and was_landed:
            self._flew_since_arming = True
            self._log("took off")
        reached = abs(self.position[2] - self._guide.takeoff_down) <= TAKEOFF_ACCEPTANCE_M
        if self.mode is Mode.TAKEOFF and not self.landed and reached:
            g = self._guide
            hold = np.array([g.hold[0], g.hold[1], g.takeoff_down])
            if self._is_ardupilot:
                self.mode = Mode.GUIDED
                self._guided_target = None
                self._log("takeoff complete", "GUIDED holds")
            else:
                self._enter(Mode.HOLD, "takeoff complete")
            g.hold = hold


def _wrap(angle: float) -> float:
    """An angle in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def step_all(vehicles: Sequence[Vehicle], dt: float) -> None:
    """Advance every vehicle by ``dt`` seconds, the physics of all in one array call.

    Modes and timeouts run per vehicle; then the vehicles that fly under their velocity
    loop go through one :func:`~sim_bridge.physics.lagged_velocity_step`, those falling with
    the motors off through one :func:`~sim_bridge.physics.double_integrator_step`, those
    turning through one :func:`~sim_bridge.physics.yaw_step` (grouped by their settings).
    The result is the same as stepping each alone (tests/mock/test_vehicle.py checks it).
    """
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    commands = []
    for v in vehicles:
        v.time += dt
        v._supervise()
        commands.append(v._command())
    lagged: dict[tuple[float, Limits], list[int]] = {}
    falling: list[int] = []
    targets: dict[int, Array] = {}
    for i, (v, (v_cmd, _, _)) in enumerate(zip(vehicles, commands, strict=True)):
        if v.landed and (not v.armed or v_cmd[2] >= 0.0):
            # on the ground, disarmed or not asked to climb: it stays put
            v.velocity = np.zeros(3)
            v.acceleration = np.zeros(3)
        elif not v.armed:  # motors off in the air: it falls
            falling.append(i)
        else:
            targets[i] = v_cmd + v._wind + v._gust.value
            lagged.setdefault((v.flight.tau_s, v._limits), []).append(i)
    for (tau, limits), idx in lagged.items():
        p, vel, a = lagged_velocity_step(
            np.array([vehicles[i].position for i in idx]),
            np.array([vehicles[i].velocity for i in idx]),
            np.array([targets[i] for i in idx]),
            dt,
            tau,
            limits,
        )
        _scatter(vehicles, idx, p, vel, a)
    if falling:
        p, vel, a = double_integrator_step(
            np.array([vehicles[i].position for i in falling]),
            np.array([vehicles[i].velocity for i in falling]),
            np.tile([0.0, 0.0, GRAVITY], (len(falling), 1)),
            dt,
        )
        _scatter(vehicles, falling, p, vel, a)
    old_yaws = [v.yaw for v in vehicles]
    turning: dict[float, list[int]] = {}
    for i, (v, (_, yaw_target, yaw_rate)) in enumerate(zip(vehicles, commands, strict=True)):
        if not v.armed or v.landed:
            continue
        rate_max = math.radians(v.flight.yaw_rate_max_deg_s)
        if yaw_rate is not None:
            v.yaw = _wrap(v.yaw + min(max(yaw_rate, -rate_max), rate_max) * dt)
        elif yaw_target is not None and yaw_target != v.yaw:
            turning.setdefault(rate_max, []).append(i)
    for rate_max, idx in turning.items():
        yaws = yaw_step(
            np.array([vehicles[i].yaw for i in idx]),
            np.array([commands[i][1] for i in idx], dtype=np.float64),
            dt,
            rate_max,
        )
        for row, i in enumerate(idx):
            vehicles[i].yaw = float(yaws[row])
    for v, old_yaw in zip(vehicles, old_yaws, strict=True):
        v._finish_step(dt, old_yaw)


def _scatter(vehicles: Sequence[Vehicle], idx: list[int], p: Array, v: Array, a: Array) -> None:
    for row, i in enumerate(idx):
        vehicles[i].position = p[row].copy()
        vehicles[i].velocity = v[row].copy()
        vehicles[i].acceleration = a[row].copy()


def _turn(vector: Array, yaw: float) -> Array:
    """A (forward, right, down) vector in NED for heading ``yaw``; NaN marks unused axes
    (the horizontal pair is used if either of its components is)."""
    out = np.nan_to_num(vector, nan=0.0)
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.array([c * out[0] - s * out[1], s * out[0] + c * out[1], out[2]])
    if not (math.isfinite(vector[0]) or math.isfinite(vector[1])):
        out[:2] = np.nan
    if not math.isfinite(vector[2]):
        out[2] = np.nan
    return out


def _limits(f: FlightSettings) -> Limits:
    return Limits(v_max=math.hypot(f.v_xy_max, max(f.v_up_max, f.v_down_max)), a_max=f.a_max)
