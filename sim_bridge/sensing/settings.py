"""``[mock.sensing]``: the simulated sensors the mock vehicles carry (docs/perception.md)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from gcs.planning.settings import CameraSettings, LidarSettings
from sim_bridge.sensing.model import SimulatedSensorSettings


class MissionOrigin(BaseModel):
    """The mission's ENU origin (the companions' ``origin``; default PX4 SITL's home)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    lat_deg: float = Field(default=47.397742, ge=-90.0, le=90.0)
    lon_deg: float = Field(default=8.545594, ge=-180.0, le=180.0)
    alt_m: float = Field(default=488.0, ge=-500.0, le=9000.0, description="as the homes' alt")


class SensingSettings(BaseModel):
    """What the simulated sensors measure with, and how (models and noise: the planner's)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    model: SimulatedSensorSettings = SimulatedSensorSettings()
    camera: CameraSettings = CameraSettings()
    lidar: LidarSettings = LidarSettings()
    origin: MissionOrigin = MissionOrigin()
    truth_max_age_s: float = Field(
        default=1.0, gt=0.0, le=60.0,
        description="target truth older than this is no target (the sensors see only clutter)",
    )
