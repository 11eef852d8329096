"""The local detector interface: one JSON datagram per measurement (docs/perception.md).

A detector on the aircraft (a camera network, a LiDAR clusterer, or ``sim_bridge``'s
simulated sensor) sends UDP datagrams to ``127.0.0.1:<port>`` of its companion, each one
JSON object::

    {"v": 1, "exposure_unix": 1765000000.123,
     "measurement": {"kind": "camera", "u_px": 612.4, "v_px": 377.9,
                     "covariance": [[6.0, 0.0], [0.0, 6.0]]}}

``measurement`` is :data:`infoswarm.domain.detection.Measurement` (camera pixel, or LiDAR
range, azimuth and elevation in the sensor frame, with its covariance); ``exposure_unix``
the time the image or scan was taken (UNIX seconds, the aircraft's clock). The detector
does not say where the UAV was: the companion adds its own pose at the exposure time.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from infoswarm.domain.detection import Measurement

DATAGRAM_VERSION: Literal[1] = 1


class DetectorDatagram(BaseModel):
    """One measurement from the local detector."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    v: Literal[1] = Field(description="version of this interface (1)")
    exposure_unix: float = Field(ge=0.0, le=1e11, description="exposure time, UNIX seconds")
    measurement: Measurement
