"""The simulated sensors in the mock vehicle process: truth in, UDP JSON detections out.

Hosted by the mock fleet's loop (:meth:`SensorDriver.tick`, a hook the fleet calls on each
physics step, under its lock): for every vehicle with a sensor whose exposure is due, it
takes the vehicle's TRUE pose (the mock's truth, no GPS error) and the target's truth
(``<p>/sim/truth`` from :mod:`sim_bridge.target_truth`, extrapolated with its velocity to
the exposure time), measures with :class:`~sim_bridge.sensing.model.SimulatedSensor`, and
sends each measurement as a :class:`~companion.sensing.datagram.DetectorDatagram` to that
vehicle's companion on ``127.0.0.1:<port>``: the local detector interface a real detector
uses, so a companion cannot tell the simulated sensor from a real one.

The exposure is stamped with the wall time the step's state is of (``MockFleet.step_unix``:
on time, however late a loaded machine runs the step; the vehicle's telemetry of that step
carries the same instant as its boot time, so the companion's pose history brackets it).

With an :class:`ExposureLog`, every exposure's true pose is written down (a diagnostic:
``benchmarks/residuals.py --exposures`` compares it with the pose each detection was
given, which separates an error of the pose from one of the measurement).
"""

from __future__ import annotations

import logging
import math
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np
import numpy.typing as npt
import pymap3d

from companion.sensing.datagram import DetectorDatagram
from infoswarm.domain.plan import Sensor
from protocol.channels import LatestValue
from protocol.messages import TargetEstimate
from protocol.receive import Received
from protocol.transport import Subscription, Transport
from sim_bridge.mock.fleet import MockFleet
from sim_bridge.mock.vehicle import Vehicle
from sim_bridge.sensing.model import ExposureClock, SimulatedSensor
from sim_bridge.sensing.settings import SensingSettings

log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]
LOCALHOST = "127.0.0.1"


@dataclass(frozen=True)
class Assignment:
    """Vehicle ``index`` carries ``sensor`` and sends its detections to ``port``."""

    index: int
    sensor: Sensor
    port: int


class ExposureLog:
    """Each exposure's vehicle and true pose (ENU m, ENU yaw), a CSV line each (``HEADER``)."""

    HEADER = "exposure_unix,vehicle,east_m,north_m,up_m,yaw_rad"

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: TextIO = path.open("w", encoding="ascii", buffering=1 << 16)
        self._file.write(self.HEADER + "\n")
        self.written = 0

    def write(self, t: float, vehicle: int, position: Array, yaw: float) -> None:
        self._file.write(f"{t:.6f},{vehicle},{position[0]:.4f},{position[1]:.4f},"
                         f"{position[2]:.4f},{yaw:.6f}\n")
        self.written += 1

    def close(self) -> None:
        self._file.close()


@dataclass
class _Carried:
    assignment: Assignment
    sensor: SimulatedSensor
    clock: ExposureClock | None = None


class SensorDriver:
    """Every vehicle's simulated sensor, stepped by the fleet (one thread: the fleet's loop)."""

    def __init__(
        self,
        vehicles: Sequence[Vehicle],
        assignments: Sequence[Assignment],
        settings: SensingSettings,
        truth: Callable[[], TargetEstimate | None],
        *,
        wall: Callable[[], float] = time.time,
        host: str = LOCALHOST,
        exposures: ExposureLog | None = None,
    ) -> None:
        self.vehicles = vehicles
        self.exposures = exposures
        self.settings = settings
        self._truth = truth
        self._wall = wall
        self._host = host
        seeds = np.random.SeedSequence(settings.model.seed).spawn(len(vehicles))
        self._carried = [
            _Carried(a, SimulatedSensor(a.sensor, settings.model, settings.camera,
                                        settings.lidar, np.random.default_rng(seeds[a.index])))
            for a in assignments
        ]
        o = settings.origin
        self._origin = (o.lat_deg, o.lon_deg, o.alt_m)
        self._frames: dict[int, tuple[Array, Array]] = {}  # vehicle -> (R, t): ENU = R NED + t
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self.sent = 0
        self.send_errors = 0
        self.no_target_ticks = 0

    def sensor(self, index: int) -> SimulatedSensor | None:
        for c in self._carried:
            if c.assignment.index == index:
                return c.sensor
        return None

    def target_at(self, t: float) -> Array | None:
        """The target's truth extrapolated to ``t``; None without a fresh one."""
        truth = self._truth()
        if truth is None or abs(t - truth.stamp) > self.settings.truth_max_age_s:
            return None
        dt = t - truth.stamp
        return np.asarray(truth.position, dtype=np.float64) + dt * np.asarray(
            truth.velocity, dtype=np.float64)

    def _frame(self, vehicle: Vehicle) -> tuple[Array, Array]:
        """The rigid map from the vehicle's home NED frame to the mission's ENU frame: both
        are rotations and translations of ECEF, so ``ENU = R NED + t`` exactly; made once
        per vehicle with pymap3d (WGS84) instead of two geodetic conversions per exposure."""
        key = id(vehicle)
        frame = self._frames.get(key)
        if frame is None:
            h = vehicle.home

            def enu(ned: tuple[float, float, float]) -> Array:
                x, y, z = pymap3d.ned2ecef(*ned, h.lat, h.lon, h.alt)
                return np.array(pymap3d.ecef2enu(x, y, z, *self._origin), dtype=np.float64)

            t = enu((0.0, 0.0, 0.0))
            r = np.column_stack([enu(axis) - t for axis in
                                 ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))])
            frame = self._frames[key] = (r, t)
        return frame

    def true_pose(self, vehicle: Vehicle) -> tuple[Array, float]:
        """The vehicle's true position in the mission's ENU frame and its true ENU yaw
        (the yaw from north of its NED frame; the two frames' north differ by the meridian
        convergence over the mission area, ~1e-5 rad per km, neglected as the companion's
        own ``yaw_ned_to_enu`` does)."""
        r, t = self._frame(vehicle)
        yaw = math.pi / 2 - vehicle.yaw
        return r @ vehicle.position + t, (yaw + math.pi) % (2 * math.pi) - math.pi

    def tick(self) -> None:
        now = self._wall()
        target: Array | None = None
        looked = False
        for c in self._carried:
            if c.clock is None:
                c.clock = ExposureClock(self.settings.model.rate_hz(c.assignment.sensor), now)
            if not c.clock.due(now):
                continue
            if not looked:
                target, looked = self.target_at(now), True
                if target is None:
                    self.no_target_ticks += 1
            position, yaw = self.true_pose(self.vehicles[c.assignment.index])
            if self.exposures is not None:
                self.exposures.write(now, c.assignment.index, position, yaw)
            for m in c.sensor.expose(target, position, yaw):
                # built of checked parts (the sensor's reports; a finite wall time), so not
                # validated again: the companion validates what it receives
                self._send(DetectorDatagram.model_construct(v=1, exposure_unix=now,
                                                            measurement=m),
                           c.assignment.port)

    def _send(self, datagram: DetectorDatagram, port: int) -> None:
        try:
            self._sock.sendto(datagram.model_dump_json().encode(), (self._host, port))
            self.sent += 1
        except OSError as exc:  # a full buffer, a companion not listening (ECONNREFUSED)
            self.send_errors += 1
            if self.send_errors == 1:
                log.warning("simulated detection not sent to port %d: %s (counted)", port, exc)

    def counts(self) -> dict[str, int]:
        out = {"sent": self.sent, "send_errors": self.send_errors,
               "no_target_ticks": self.no_target_ticks}
        for c in self._carried:
            for k, v in c.sensor.counts.items():
                out[f"{c.assignment.index}.{k}"] = v
        return out

    def close(self) -> None:
        self._sock.close()
        if self.exposures is not None:
            self.exposures.close()


class TruthFeed:
    """The newest target truth on ``<p>/sim/truth``, as the driver's ``truth`` callable."""

    def __init__(self, transport: Transport) -> None:
        self._newest: LatestValue[Received[TargetEstimate]] = LatestValue()
        self._sub: Subscription[TargetEstimate] = transport.subscribe(
            transport.keys.sim_truth, TargetEstimate, self._newest.put
        )

    def __call__(self) -> TargetEstimate | None:
        got = self._newest.get()
        return None if got is None else got.body

    def close(self) -> None:
        self._sub.close()


def attach(
    fleet: MockFleet, assignments: Sequence[Assignment], settings: SensingSettings,
    transport: Transport, exposures: ExposureLog | None = None,
) -> tuple[SensorDriver, TruthFeed]:
    """Sensors on ``fleet``'s vehicles, stepped by its loop, the truth from ``transport``
    (close both after the fleet)."""
    feed = TruthFeed(transport)
    driver = SensorDriver(fleet.vehicles, assignments, settings, feed,
                          wall=lambda: fleet.step_unix, exposures=exposures)
    with fleet.lock:
        fleet.step_hooks.append(driver.tick)
    return driver, feed
