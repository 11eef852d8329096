"""The pure vehicle on a virtual clock: modes, timeouts, the ground and the physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.mock import Flavour, LandedState, MockSettings, Mode, Setpoint, Vehicle
from sim_bridge.mock.enums import MavResult
from sim_bridge.mock.settings import EnvironmentSettings, FlightSettings

DT = 0.02
NAN3 = np.full(3, np.nan)


def make(flavour: Flavour = Flavour.PX4, **flight: float | str) -> Vehicle:
    s = MockSettings(flavour=flavour, flight=FlightSettings(**flight))  # type: ignore[arg-type]
    return Vehicle(s, s.home, np.random.default_rng(0))


def run(v: Vehicle, seconds: float, sp: Setpoint | None = None) -> None:
    for _ in range(round(seconds / DT)):
        if sp is not None:
            v.setpoint(sp)
        v.step(DT)


def velocity(vn: float, ve: float = 0.0, vd: float = 0.0) -> Setpoint:
    return Setpoint(position=NAN3, velocity=np.array([vn, ve, vd]))


def airborne(flavour: Flavour = Flavour.PX4, **flight: float | str) -> Vehicle:
    v = make(flavour, **flight)
    if flavour is Flavour.ARDUPILOT:
        assert v.set_mode(Mode.GUIDED) == MavResult.ACCEPTED
    assert v.arm() == MavResult.ACCEPTED
    assert v.takeoff(5.0) == MavResult.ACCEPTED
    run(v, 8.0)
    assert not v.landed
    assert v.position[2] == pytest.approx(-5.0, abs=0.05)
    return v


def test_takeoff_climbs_to_the_altitude_and_holds_there() -> None:
    v = make()
    assert v.mode is Mode.HOLD and v.landed_state is LandedState.ON_GROUND
    assert v.arm() == MavResult.ACCEPTED
    assert v.takeoff(None) == MavResult.ACCEPTED  # PX4 MIS_TAKEOFF_ALT
    v.step(DT)
    assert v.landed_state is LandedState.TAKEOFF
    peak_climb = 0.0
    for _ in range(400):
        v.step(DT)
        peak_climb = max(peak_climb, -float(v.velocity[2]))
    assert v.mode is Mode.HOLD
    assert v.landed_state is LandedState.IN_AIR
    assert v.position[2] == pytest.approx(-2.5, abs=0.02)
    assert peak_climb <= v.flight.takeoff_speed + 1e-9  # MPC_TKO_SPEED
    np.testing.assert_allclose(v.position[:2], 0.0, atol=1e-9)


def test_offboard_is_refused_without_a_recent_setpoint() -> None:
    v = airborne()
    assert v.set_mode(Mode.OFFBOARD) == MavResult.TEMPORARILY_REJECTED
    v.setpoint(velocity(1.0))
    run(v, 0.6)  # older than offboard_entry_max_age_s = 0.5 s
    assert v.set_mode(Mode.OFFBOARD) == MavResult.TEMPORARILY_REJECTED
    v.setpoint(velocity(1.0))
    assert v.set_mode(Mode.OFFBOARD) == MavResult.ACCEPTED


@pytest.mark.parametrize("flavour", [Flavour.PX4, Flavour.ARDUPILOT])
def test_a_demanded_stream_lead_is_enforced_and_a_gap_restarts_it(flavour: Flavour) -> None:
    v = airborne(flavour, offboard_entry_lead_s=1.0)
    streamed = Mode.OFFBOARD if flavour is Flavour.PX4 else Mode.GUIDED
    assert v.set_mode(Mode.HOLD) == MavResult.ACCEPTED
    run(v, 0.5, velocity(0.0))
    assert v.set_mode(streamed) == v.rules.refused
    assert "setpoints streamed 0.50 s, 1.00 s wanted first" in v.events[-1].detail
    run(v, 0.4, velocity(0.0))
    assert v.set_mode(streamed) == v.rules.refused  # 0.90 s < 1 s
    run(v, 0.6)  # a gap longer than offboard_entry_max_age_s: the stream starts again
    run(v, 0.8, velocity(0.0))
    assert v.set_mode(streamed) == v.rules.refused
    run(v, 0.22, velocity(0.0))
    assert v.set_mode(streamed) == MavResult.ACCEPTED and v.mode is streamed


def test_ardupilot_takes_off_in_guided_without_a_stream_even_when_a_lead_is_demanded() -> None:
    v = make(Flavour.ARDUPILOT, offboard_entry_lead_s=1.0)
    assert v.set_mode(Mode.GUIDED) == MavResult.ACCEPTED


@pytest.mark.parametrize("period", [0.02, 0.1, 0.45])
def test_offboard_loss_falls_back_to_hold_within_timeout_plus_one_period(period: float) -> None:
    v = airborne()
    timeout = v.flight.offboard_loss_timeout_s
    v.setpoint(velocity(2.0))
    assert v.set_mode(Mode.OFFBOARD) == MavResult.ACCEPTED
    t_last = v.time
    every = round(period / DT)
    for k in range(round(3.0 / DT)):  # a stream at 1/period, for 3 s
        if k % every == 0:
            v.setpoint(velocity(2.0))
            t_last = v.time
        v.step(DT)
        assert v.mode is Mode.OFFBOARD, f"left offboard at {v.time} with the stream on"
    while v.mode is Mode.OFFBOARD:
        v.step(DT)
    assert v.mode is Mode.HOLD
    assert timeout < v.time - t_last <= timeout + DT + 1e-9


def test_offboard_loss_action_land_lands_and_disarms() -> None:
    v = airborne(offboard_loss_action="land")
    v.setpoint(velocity(0.0))
    v.set_mode(Mode.OFFBOARD)
    run(v, 1.5)
    assert v.mode is Mode.LAND
    assert v.landed_state is LandedState.LANDING
    run(v, 15.0)
    assert v.landed and not v.armed


def test_offboard_velocity_is_followed_with_the_lag_and_the_limits() -> None:
    v = airborne()
    v.setpoint(velocity(100.0))  # far beyond MPC_XY_VEL_MAX
    v.set_mode(Mode.OFFBOARD)
    speeds, accels = [], []
    for _ in range(round(10.0 / DT)):
        v.setpoint(velocity(100.0))
        v.step(DT)
        speeds.append(float(np.linalg.norm(v.velocity)))
        accels.append(float(np.linalg.norm(v.acceleration)))
    assert max(speeds) <= v.flight.v_xy_max + 1e-9
    assert max(accels) <= v.flight.a_max + 1e-9
    assert speeds[-1] == pytest.approx(v.flight.v_xy_max, rel=1e-3)


def test_position_setpoint_is_reached_within_tolerance_and_time() -> None:
    v = airborne()
    target = np.array([10.0, -5.0, -8.0])
    sp = Setpoint(position=target, velocity=NAN3, yaw=math.radians(90.0))
    v.setpoint(sp)
    v.set_mode(Mode.OFFBOARD)
    run(v, 15.0, sp)
    np.testing.assert_allclose(v.position, target, atol=0.05)
    assert v.yaw == pytest.approx(math.radians(90.0), abs=1e-6)


def test_type_mask_axes_mix_velocity_and_position() -> None:
    v = airborne()
    sp = Setpoint(position=np.array([np.nan, np.nan, -3.0]), velocity=np.array([1.0, 0.0, np.nan]))
    v.setpoint(sp)
    v.set_mode(Mode.OFFBOARD)
    run(v, 6.0, sp)
    assert v.velocity[0] == pytest.approx(1.0, abs=1e-3)
    assert v.position[2] == pytest.approx(-3.0, abs=0.05)


def test_body_frame_velocity_is_rotated_by_the_yaw() -> None:
    v = airborne()
    yaw_east = Setpoint(position=NAN3, velocity=np.zeros(3), yaw=math.pi / 2)
    v.setpoint(yaw_east)
    v.set_mode(Mode.OFFBOARD)
    run(v, 5.0, yaw_east)
    forward = Setpoint(position=NAN3, velocity=np.array([1.0, 0.0, 0.0]), body=True)
    run(v, 3.0, forward)
    assert v.velocity[1] == pytest.approx(1.0, abs=0.01)  # forward is east
    assert abs(v.velocity[0]) < 0.01


def test_disarm_in_flight_is_refused_unless_forced_and_then_it_falls() -> None:
    v = airborne()
    assert v.disarm() == MavResult.TEMPORARILY_REJECTED
    assert v.armed
    assert v.disarm(force=True) == MavResult.ACCEPTED
    assert not v.armed
    assert v.arm() == MavResult.TEMPORARILY_REJECTED  # falling: re-arm only when forced
    run(v, 0.5)
    assert v.velocity[2] == pytest.approx(9.80665 * 0.5, rel=0.05)  # free fall
    run(v, 1.0)
    assert v.landed and np.all(v.velocity == 0.0) and v.position[2] == 0.0


def test_forced_rearm_in_the_air_recovers() -> None:
    v = airborne()
    v.disarm(force=True)
    run(v, 0.3)
    assert v.arm(force=True) == MavResult.ACCEPTED
    run(v, 6.0)
    assert not v.landed and abs(v.velocity[2]) < 0.05


def test_vehicle_on_the_ground_stays_put_unless_asked_to_climb() -> None:
    v = make()
    v.arm()
    v.setpoint(velocity(3.0, 2.0, 0.5))  # horizontal and downward: nothing happens
    v.set_mode(Mode.OFFBOARD)
    run(v, 2.0, velocity(3.0, 2.0, 0.5))
    assert v.landed and np.all(v.position == 0.0)
    run(v, 2.0, velocity(0.0, 0.0, -1.0))
    assert not v.landed and v.position[2] < -0.5


def test_armed_unused_vehicle_disarms_by_itself() -> None:
    v = make()
    v.arm()
    run(v, v.flight.disarm_preflight_s - 0.1)
    assert v.armed
    run(v, 0.2)
    assert not v.armed  # PX4 COM_DISARM_PRFLT


def test_land_descends_slowly_near_the_ground_then_disarms() -> None:
    v = airborne()
    assert v.land() == MavResult.ACCEPTED
    touchdown_speed = 0.0
    while not v.landed:
        touchdown_speed = float(v.velocity[2])
        v.step(DT)
    assert touchdown_speed == pytest.approx(v.flight.land_speed, abs=0.02)  # MPC_LAND_SPEED
    run(v, v.flight.disarm_after_land_s + DT)
    assert not v.armed


def test_return_to_launch_climbs_flies_home_and_lands() -> None:
    v = airborne(rtl_altitude_m=10.0)
    v.setpoint(velocity(3.0, 4.0))
    v.set_mode(Mode.OFFBOARD)
    run(v, 5.0, velocity(3.0, 4.0))
    assert v.return_to_launch() == MavResult.ACCEPTED
    max_height = 0.0
    for _ in range(round(60.0 / DT)):
        v.step(DT)
        max_height = max(max_height, -float(v.position[2]))
        if not v.armed:
            break
    assert max_height == pytest.approx(10.0, abs=0.3)
    assert v.landed and not v.armed
    np.testing.assert_allclose(v.position[:2], 0.0, atol=0.6)


def test_ardupilot_guided_velocity_stops_after_its_timeout() -> None:
    v = airborne(Flavour.ARDUPILOT)
    assert v.mode is Mode.GUIDED
    v.setpoint(velocity(2.0))
    run(v, 2.9)
    assert v.velocity[0] == pytest.approx(2.0, abs=0.01)
    run(v, 0.2)  # 3.1 s after the setpoint: past GUIDED_POSVEL_TIMEOUT_MS
    stopped_at = v.position.copy()
    assert any(e.what == "guided velocity timeout" for e in v.events)
    run(v, 6.0)
    assert abs(v.velocity[0]) < 0.02  # it stopped and holds, still in GUIDED
    assert np.linalg.norm(v.position - stopped_at) < 1.5  # braking distance at 2 m/s
    assert v.mode is Mode.GUIDED


def test_ardupilot_takeoff_needs_guided_and_armed() -> None:
    v = make(Flavour.ARDUPILOT)
    assert v.mode is Mode.MANUAL
    assert v.takeoff(5.0) == MavResult.FAILED
    v.set_mode(Mode.GUIDED)
    assert v.takeoff(5.0) == MavResult.FAILED  # not armed
    v.arm()
    assert v.takeoff(5.0) == MavResult.ACCEPTED
    assert v.mode_name == "GUIDED"
    assert v.set_mode(Mode.OFFBOARD) == MavResult.DENIED  # no such mode on ArduPilot


def test_same_seed_same_flight_with_wind_and_gps_noise() -> None:
    env = EnvironmentSettings(wind_ned=(1.0, 0.0, 0.0), gust_std=0.5, gps_std_h=1.0, gps_std_v=2.0)
    s = MockSettings(environment=env)

    def fly(seed: int) -> np.ndarray:
        v = Vehicle(s, s.home, np.random.default_rng(seed))
        v.arm()
        v.takeoff(5.0)
        out = []
        for _ in range(300):
            v.step(DT)
            out.append(np.concatenate([v.position, v.estimated_position]))
        return np.array(out)

    a, b, c = fly(7), fly(7), fly(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.abs(a[:, 3:] - a[:, :3]).max() > 0.1  # the GPS error is there


def test_gauss_markov_has_its_stated_deviation() -> None:
    from sim_bridge.mock.environment import GaussMarkov

    gm = GaussMarkov(np.full(2000, 0.7), tau=1.0, rng=np.random.default_rng(3))
    for _ in range(50):
        gm.step(0.1)
    assert np.std(gm.value) == pytest.approx(0.7, rel=0.06)  # 2000 samples: ~1.6 % s.e.


def test_stepping_the_fleet_at_once_equals_stepping_each_alone() -> None:
    """step_all batches the physics; on 30 seeded random vehicles in every kind of state
    (offboard with random setpoints, taking off, falling, on the ground, turning) it must
    agree with Vehicle.step to 1e-12."""
    from sim_bridge.mock.vehicle import step_all

    def fleet() -> list[Vehicle]:
        rng = np.random.default_rng(11)
        s = MockSettings(environment=EnvironmentSettings(gust_std=0.3, gps_std_h=0.5))
        out = []
        for k in range(30):
            v = Vehicle(s, s.home, np.random.default_rng(100 + k))
            kind = k % 5
            if kind != 4:
                v.arm()
                v.takeoff(float(rng.uniform(2.0, 8.0)))
            out.append(v)
        return out

    def drive(vs: list[Vehicle], t: int, rng: np.random.Generator) -> None:
        for k, v in enumerate(vs):
            if k % 5 in (0, 1) and t >= 200:
                sp = Setpoint(
                    position=NAN3 if k % 5 == 0 else rng.normal(scale=5.0, size=3),
                    velocity=rng.normal(scale=3.0, size=3),
                    yaw=float(rng.uniform(-3.0, 3.0)) if k % 2 else None,
                    yaw_rate=None if k % 2 else float(rng.normal()),
                )
                v.setpoint(sp)
                if t == 200:
                    v.set_mode(Mode.OFFBOARD)
            if k % 5 == 2 and t == 250:
                v.disarm(force=True)

    alone, together = fleet(), fleet()
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    for t in range(400):
        drive(alone, t, rng_a)
        drive(together, t, rng_b)
        for v in alone:
            v.step(DT)
        step_all(together, DT)
    for a, b in zip(alone, together, strict=True):
        np.testing.assert_allclose(b.position, a.position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.velocity, a.velocity, rtol=0, atol=1e-12)
        assert (a.yaw, a.mode, a.armed, a.landed) == (b.yaw, b.mode, b.armed, b.landed)
    kinds = {(v.mode, v.armed, v.landed) for v in together}
    assert len(kinds) >= 3  # the states really differ


def test_ardupilot_guided_request_during_takeoff_changes_nothing() -> None:
    v = make(Flavour.ARDUPILOT)
    v.set_mode(Mode.GUIDED)
    v.arm()
    v.takeoff(6.0)
    run(v, 1.0)
    assert v.set_mode(Mode.GUIDED) == MavResult.ACCEPTED  # it already shows GUIDED
    run(v, 8.0)
    assert v.mode is Mode.GUIDED
    assert v.position[2] == pytest.approx(-6.0, abs=0.05)


def test_offboard_velocity_flies_exactly_the_shared_lagged_model() -> None:
    """The mock and the offline simulator fly alike: in offboard, a velocity setpoint within
    the limits gives exactly sim_bridge.physics.lagged_velocity_step's trajectory."""
    from sim_bridge.physics import Limits, lagged_velocity_step

    v = airborne()
    cmd = np.array([2.0, -1.0, -0.5])
    sp = Setpoint(position=NAN3, velocity=cmd)
    v.setpoint(sp)
    v.set_mode(Mode.OFFBOARD)
    p, vel = v.position[None, :].copy(), v.velocity[None, :].copy()
    f = v.flight
    limits = Limits(v_max=math.hypot(f.v_xy_max, max(f.v_up_max, f.v_down_max)), a_max=f.a_max)
    for _ in range(200):
        v.setpoint(sp)
        v.step(DT)
        p, vel, _ = lagged_velocity_step(p, vel, cmd[None, :], DT, f.tau_s, limits)
        np.testing.assert_allclose(v.position, p[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(v.velocity, vel[0], rtol=0, atol=1e-12)
