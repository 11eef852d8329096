"""Formation flight control: the law each companion runs for its own UAV.

Pure math on plain floats (per UAV) and arrays (all UAVs, for the simulator); no I/O, no
clock. The public face::

    settings = preset("default")                  # or ControlSettings(...), preset("paper")
    params = ControlParams.from_settings(settings)
    geometry = SlotGeometry.from_plan(plan, slot)
    sp = control_step(own, others, geometry, target, dt, params)   # -> Setpoint

``control_step_batched`` is the same law for every UAV at once.
"""

from companion.control.batched import BatchedSetpoints, FormationArrays, control_step_batched
from companion.control.law import OthersScreen, control_step, face_target_yaw
from companion.control.lyapunov import lyapunov
from companion.control.settings import PRESETS, ControlSettings, Damping, Law, preset
from companion.control.types import (
    ControlParams,
    NeighbourKinematics,
    Setpoint,
    SetpointStatus,
    SlotGeometry,
    TargetPrediction,
    UavKinematics,
)

__all__ = [
    "PRESETS",
    "BatchedSetpoints",
    "ControlParams",
    "ControlSettings",
    "Damping",
    "FormationArrays",
    "Law",
    "NeighbourKinematics",
    "OthersScreen",
    "Setpoint",
    "SetpointStatus",
    "SlotGeometry",
    "TargetPrediction",
    "UavKinematics",
    "control_step",
    "control_step_batched",
    "face_target_yaw",
    "lyapunov",
    "preset",
]
