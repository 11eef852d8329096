"""The paper's "Performance of different flight control" metrics, from one run.

- mean path length per UAV, m;
- velocity error ``|v_i - v_t|``: mean over UAVs and steps, and max, m/s;
- mean final position error ``|p_i(T) - p_i*(T)|`` over UAVs, m;
- ``E_total = sum_i int |u_i|^2 dt`` of the acceleration the vehicle got (m = 1 kg), and
  the same of the commanded one, m^2/s^3;
- and, beyond the table: the time to converge (from the start to the first time after
  which every UAV stays within ``CONVERGED_M`` of its slot; inf if never), s; the closest
  approach of any pair, m; and the largest formation error ``|e_ij|`` at the end, m.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sim_bridge.simulator.swarm import Array, SimResult


@dataclass(frozen=True)
class FlightMetrics:
    path_length_m: float
    velocity_error_mean_mps: float
    velocity_error_max_mps: float
    final_position_error_m: float
    e_total: float
    e_total_commanded: float
    min_separation_m: float
    final_formation_error_max_m: float
    time_to_converge_s: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


CONVERGED_M = 0.5
"""Within this of its slot a UAV has converged (the demo's criterion, gcs/summary.py)."""


def time_to_converge(r: SimResult, within_m: float = CONVERGED_M) -> float:
    """From the start to the first time after which every UAV stays within ``within_m``
    of its slot, s; inf if the run ends before."""
    worst = np.linalg.norm(position_errors(r), axis=2).max(axis=1)
    late = np.nonzero(worst >= within_m)[0]
    if late.size == 0:
        return 0.0
    if late[-1] + 1 >= r.t.size:
        return float("inf")
    return float(r.t[late[-1] + 1] - r.t[0])


def min_separation(p: Array) -> float:
    """Closest approach of any two UAVs over a trajectory ``(N, M, 3)``, m."""
    m = p.shape[1]
    if m < 2:
        return float("inf")
    i, j = np.triu_indices(m, 1)
    return float(np.linalg.norm(p[:, i] - p[:, j], axis=2).min())


def position_errors(r: SimResult) -> Array:
    """``p_i(t) - p_i*(t)`` over time, (N+1, M, 3)."""
    return np.asarray(r.p - r.slots_p)


def flight_metrics(r: SimResult) -> FlightMetrics:
    path = np.linalg.norm(np.diff(r.p, axis=0), axis=2).sum(axis=0)
    verr = np.linalg.norm(r.v - r.target_v[:, None, :], axis=2)
    final = np.linalg.norm(position_errors(r)[-1], axis=1)
    q = r.p[-1] - r.offsets
    e = [float(np.linalg.norm(q[i] - q[j])) for i, j in r.edges]
    return FlightMetrics(
        path_length_m=float(path.mean()),
        velocity_error_mean_mps=float(verr.mean()),
        velocity_error_max_mps=float(verr.max()),
        final_position_error_m=float(final.mean()),
        e_total=float(np.sum(r.u_applied**2) * r.dt),
        e_total_commanded=float(np.sum(r.u_command**2) * r.dt),
        min_separation_m=min_separation(r.p),
        final_formation_error_max_m=max(e, default=0.0),
        time_to_converge_s=time_to_converge(r),
    )
