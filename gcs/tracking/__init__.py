"""Fusion of detections into the target track, and what a formation predicts for it.

- :mod:`gcs.tracking.fusion`: :class:`DetectionTracker`, the EKF of detections (reorder,
  gate, start, loss, counters), a :class:`gcs.tracker.TargetTracker`;
- :mod:`gcs.tracking.ekf`: the filter's pure steps on the planner's sensor model;
- :mod:`gcs.tracking.riccati`: the steady-state covariance a formation predicts;
- :mod:`gcs.tracking.nees`: the consistency check;
- :mod:`gcs.tracking.synthetic`: detection streams for the tests and benchmarks.
"""

from gcs.tracking.fusion import DetectionTracker, FusionCounters, Outcome
from gcs.tracking.nees import nees_interval, position_nees
from gcs.tracking.riccati import SensorSchedule, SteadyState, plan_steady_state, steady_state
from gcs.tracking.settings import FusionSettings

__all__ = [
    "DetectionTracker",
    "FusionCounters",
    "FusionSettings",
    "Outcome",
    "SensorSchedule",
    "SteadyState",
    "nees_interval",
    "plan_steady_state",
    "position_nees",
    "steady_state",
]
