"""Fly a planned formation with the batched controller, offline and faster than real time.

Fixed step ``dt = 1 / scenario.rate_hz``; the vehicle model from :mod:`sim_bridge.physics`
(the double integrator, or the mock vehicle's lagged velocity model, both semi-implicit
Euler). At each control time (every step, or every few when the controller runs slower)
the controller sees the states (with seeded noise if set) and the target at that time;
its setpoint is held until the next one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.control import ControlParams, ControlSettings, FormationArrays
from companion.control.batched import control_step_batched
from infoswarm.domain.plan import Plan, Sensor
from infoswarm.errors import FieldProblem, SettingsError
from sim_bridge.physics import Limits, double_integrator_step, lagged_velocity_step
from sim_bridge.simulator.scenario import ScenarioSettings, VehicleModel, start_line, target_track

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SimResult:
    """One run. Time-indexed arrays have ``steps + 1`` rows (states) or ``steps`` (inputs)."""

    t: Array  # (N+1,) s
    p: Array  # (N+1, M, 3) m
    v: Array  # (N+1, M, 3) m/s
    u_applied: Array  # (N, M, 3) acceleration the vehicle got, m/s^2
    u_command: Array  # (N, M, 3) commanded u / m, m/s^2
    target_p: Array  # (N+1, 3)
    target_v: Array  # (N+1, 3)
    offsets: Array  # (M, 3)
    sensors: tuple[Sensor, ...]
    leader: int
    edges: tuple[tuple[int, int], ...]
    dt: float

    @property
    def slots_p(self) -> Array:
        """Each slot's desired position over time, (N+1, M, 3)."""
        return np.asarray(self.target_p[:, None, :] + self.offsets[None, :, :])


def simulate(
    plan: Plan,
    control: ControlSettings,
    scenario: ScenarioSettings | None = None,
    start: Array | None = None,
) -> SimResult:
    """Fly ``plan`` about the scenario's target from ``start`` (default: the start line).

    The vehicles step at ``scenario.rate_hz``; the controller runs at ``control.rate_hz``,
    which must divide it, and its setpoint is held in between (as an autopilot holds the
    last setpoint it got).
    """
    scenario = scenario or ScenarioSettings()
    ratio = scenario.rate_hz / control.rate_hz
    hold = round(ratio)
    if hold < 1 or abs(ratio - hold) > 1e-9:
        raise SettingsError(
            [
                FieldProblem(
                    field="control.rate_hz",
                    value=control.rate_hz,
                    allowed=f"must divide scenario.rate_hz = {scenario.rate_hz:g}",
                )
            ]
        )
    lagged = scenario.vehicle is VehicleModel.LAGGED_VELOCITY
    if lagged and control.vehicle_lag_s == 0.0:
        # the controller is told its vehicle's lag, as a companion is told its autopilot's
        control = control.model_copy(update={"vehicle_lag_s": scenario.lag_tau_s})
    params = ControlParams.from_settings(control)
    formation = FormationArrays.from_plan(plan)
    m = plan.size
    n = scenario.steps
    dt = scenario.dt
    tp, tv = target_track(scenario, np.asarray(plan.target, dtype=np.float64))
    p = start_line(scenario, m, tp[0]) if start is None else np.array(start, dtype=np.float64)
    v = np.zeros((m, 3))
    limits = Limits(control.v_max_mps, control.a_max_mps2) if control.limits else Limits()
    rng = np.random.default_rng(scenario.seed)
    noise = scenario.state_noise_m

    ps = np.empty((n + 1, m, 3))
    vs = np.empty((n + 1, m, 3))
    ua = np.empty((n, m, 3))
    uc = np.empty((n, m, 3))
    ps[0], vs[0] = p, v
    yaw = np.zeros(m)
    period = hold * dt
    for k in range(n):
        if k % hold == 0:
            seen = p + rng.normal(scale=noise, size=p.shape) if noise > 0 else p
            sp = control_step_batched(seen, v, formation, tp[k], tv[k], period, params, yaw)
            yaw = sp.yaw
        if lagged:
            p, v, a = lagged_velocity_step(p, v, sp.velocity, dt, scenario.lag_tau_s, limits)
        else:
            p, v, a = double_integrator_step(p, v, sp.accel, dt, limits)
        ps[k + 1], vs[k + 1], ua[k], uc[k] = p, v, a, sp.accel
    return SimResult(
        t=np.arange(n + 1, dtype=np.float64) * dt,
        p=ps,
        v=vs,
        u_applied=ua,
        u_command=uc,
        target_p=tp,
        target_v=tv,
        offsets=formation.offsets,
        sensors=tuple(s.sensor for s in plan.slots),
        leader=plan.leader,
        edges=plan.edges,
        dt=dt,
    )
