"""What the plan predicts: the steady-state covariance the fusion filter should reach.

The model is the filter's: the constant-velocity state with white acceleration of density
``q``, and each sensor of the formation updating at its rate with the planner's Jacobian
at its slot (the target at the origin, the sensor at its offset, facing it), noise ``R``
inflated to ``R_eff = R + sigma_pose^2 J J^T`` by the UAV's own position error and to
``R_eff / p_d`` by the detection probability (the expected information per scheduled
update: exact for the information rate, which is what the steady state of a filter
updating much faster than its own time constant depends on).

**The recursion.** Sensor ``i`` fires at ``phase_i + k / rate_i``. Over one hyperperiod
``T`` (the least common multiple of the sensors' periods: 0.1 s for 30 Hz and 10 Hz) the
map ``P(0-) -> P(T-)`` predicts between the firing times and applies, at each, the
stacked update of every sensor that fires then (the discrete Riccati equation of the
periodic system). It is iterated from ``P = 100 m^2 I`` to its fixed point (relative change
of ``P`` below ``tol``).

**The figure.** At the fixed point, the *time average* of ``P`` over the hyperperiod,
integrated exactly between the updates (``tr P_pos(tau)`` is a cubic in the time since the
last update). An RMSE measured over time at instants unrelated to the sensors' schedule
(the service's loop, the demo's samples) estimates ``sqrt(mean tr P_pos(t))``, so
``sigma = sqrt(tr <P_pos>)`` is the figure to compare with it. ``P`` just after the last
update of the hyperperiod is returned too; it differs little when the sensors fire much
faster than the filter's time constant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from gcs.planning.sensors import (
    camera_jacobian,
    camera_noise,
    facing_yaw,
    lidar_jacobian,
    lidar_noise,
)
from gcs.planning.settings import SensorSettings
from gcs.tracking.ekf import predict
from infoswarm.domain.plan import Plan, Sensor

Array = npt.NDArray[np.float64]


class SensorSchedule(BaseModel):
    """How often the sensors measure (spec "The perception loop" defaults)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    camera_hz: float = Field(default=30.0, gt=0.0, le=1000.0, description="camera rate, Hz")
    lidar_hz: float = Field(default=10.0, gt=0.0, le=1000.0, description="LiDAR rate, Hz")
    detection_probability: float = Field(
        default=0.95, gt=0.0, le=1.0,
        description="probability a measurement is taken while the target is in view",
    )


@dataclass(frozen=True)
class SteadyState:
    """The filter's predicted steady state."""

    sigma_m: float  # sqrt(trace of the time-averaged position covariance)
    sigma_after_update_m: float  # sqrt(trace P_pos) just after the hyperperiod's last update
    mean_covariance: Array  # (6, 6), time-averaged over the hyperperiod
    hyperperiod_s: float
    periods: int  # hyperperiods iterated to the fixed point


def _hyperperiod(rates: list[float]) -> Fraction:
    periods = [1 / Fraction(r).limit_denominator(10_000) for r in rates]
    num = math.lcm(*(p.numerator for p in periods))
    den = math.gcd(*(p.denominator for p in periods))
    return Fraction(num, den)


def steady_state(
    offsets: Array,
    sensors: list[Sensor],
    *,
    schedule: SensorSchedule | None = None,
    sensor_settings: SensorSettings | None = None,
    accel_psd: float = 0.01,
    position_sigma_m: float = 0.0,
    phases_s: list[float] | None = None,
    tol: float = 1e-10,
    max_periods: int = 200_000,
) -> SteadyState:
    """Steady state of the fusion filter for sensors at ``offsets`` (n, 3) from the target
    (ENU, m), each facing it, of the given kinds; ``phases_s`` the first firing time of
    each (default: all at 0, i.e. synchronous). See the module's docstring."""
    sched = schedule or SensorSchedule()
    ss = sensor_settings or SensorSettings()
    r = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    if len(sensors) != r.shape[0] or r.shape[0] == 0:
        raise ValueError("one sensor kind per offset, at least one sensor")
    phases = phases_s or [0.0] * len(sensors)
    target = np.zeros((1, 3))
    jac: list[Array] = []
    noise: list[Array] = []
    rates: list[float] = []
    for off, kind in zip(r, sensors, strict=True):
        uav = off[None]
        if kind is Sensor.CAMERA:
            j = camera_jacobian(target, uav, facing_yaw(uav), ss.camera)[0]
            q_m, rate = camera_noise(ss.camera), sched.camera_hz
        else:
            j = lidar_jacobian(target, uav)[0]
            q_m, rate = lidar_noise(ss.lidar), sched.lidar_hz
        q_eff = q_m + position_sigma_m**2 * (j @ j.T)
        jac.append(j)
        noise.append(q_eff / sched.detection_probability)
        rates.append(rate)
    hyper = _hyperperiod(rates)
    period = float(hyper)
    # firing times in [0, T): group the sensors that fire together into one stacked update
    events: dict[float, list[int]] = {}
    for i, (rate, ph) in enumerate(zip(rates, phases, strict=True)):
        n_fire = round(float(hyper * Fraction(rate).limit_denominator(10_000)))
        for k in range(n_fire):
            t = round((ph + k / rate) % period, 12)
            events.setdefault(t, []).append(i)
    times = sorted(events)
    stacked = []
    for t in times:
        idx = events[t]
        h = np.zeros((sum(jac[i].shape[0] for i in idx), 6))
        rr = np.zeros((h.shape[0], h.shape[0]))
        row = 0
        for i in idx:
            m = jac[i].shape[0]
            h[row:row + m, :3] = jac[i]
            rr[row:row + m, row:row + m] = noise[i]
            row += m
        stacked.append((h, rr))
    x0 = np.zeros(6)

    def one_period(p: Array) -> tuple[Array, list[tuple[float, Array]]]:
        after: list[tuple[float, Array]] = []
        t_prev = 0.0
        for t, (h, rr) in zip(times, stacked, strict=True):
            _, p = predict(x0, p, t - t_prev, accel_psd)
            s = h @ p @ h.T + rr
            k = np.linalg.solve(s, h @ p).T
            p = p - k @ s @ k.T
            p = 0.5 * (p + p.T)
            after.append((t, p))
            t_prev = t
        _, p = predict(x0, p, period - t_prev, accel_psd)
        return p, after

    p = 100.0 * np.eye(6)
    after: list[tuple[float, Array]] = []
    periods = 0
    for periods in range(1, max_periods + 1):  # noqa: B007
        p_next, after = one_period(p)
        change = float(np.max(np.abs(p_next - p))) / max(float(np.max(np.abs(p_next))), 1e-300)
        p = p_next
        if change < tol:
            break
    else:
        raise RuntimeError(f"the Riccati recursion did not converge in {max_periods} periods")
    # time average: P(tau) after an update at t_i, for tau in [0, h_i), integrated exactly
    mean = np.zeros((6, 6))
    ends = [t for t, _ in after[1:]] + [period + after[0][0]]
    for (t, pa), t_end in zip(after, ends, strict=True):
        h_i = t_end - t
        pp, pv, vv = pa[:3, :3], pa[:3, 3:], pa[3:, 3:]
        eye = np.eye(3)
        blk_pp = (pp * h_i + (pv + pv.T) * h_i**2 / 2 + vv * h_i**3 / 3
                  + accel_psd * h_i**4 / 12 * eye)
        blk_pv = pv * h_i + vv * h_i**2 / 2 + accel_psd * h_i**3 / 6 * eye
        blk_vv = vv * h_i + accel_psd * h_i**2 / 2 * eye
        mean += np.block([[blk_pp, blk_pv], [blk_pv.T, blk_vv]])
    mean /= period
    last = after[-1][1]
    return SteadyState(
        sigma_m=float(math.sqrt(np.trace(mean[:3, :3]))),
        sigma_after_update_m=float(math.sqrt(np.trace(last[:3, :3]))),
        mean_covariance=mean,
        hyperperiod_s=period,
        periods=periods,
    )


def plan_steady_state(
    plan: Plan,
    *,
    schedule: SensorSchedule | None = None,
    sensor_settings: SensorSettings | None = None,
    accel_psd: float = 0.01,
    position_sigma_m: float = 0.0,
) -> SteadyState:
    """:func:`steady_state` of a plan's formation (its slots' offsets and sensors)."""
    return steady_state(
        plan.offsets(), [s.sensor for s in plan.slots], schedule=schedule,
        sensor_settings=sensor_settings, accel_psd=accel_psd, position_sigma_m=position_sigma_m,
    )
