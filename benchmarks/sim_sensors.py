"""Benchmark: the mock's simulated sensors, one physics step of a fleet whose every sensor
sees the target (the cost the mock's loop pays for them, without its sockets' peers).

    .venv/bin/python benchmarks/sim_sensors.py [--count 48] [--ticks 1000] [--repeat 5]

Every vehicle stands 8 m west of the target facing it; vehicle i carries a LiDAR for
i < count / 6 (the demo's mix), a camera otherwise. Each repeat runs ``--ticks`` steps of
:meth:`SensorDriver.tick` at 50 Hz of simulated time (a camera exposes on 3 of 5 ticks, a
LiDAR on 1 of 5) and the detections go to a closed port on loopback, as a companion that is
not listening (sent all the same: the cost of the send is in). It prints the median over
the repeats of the time per tick, per detection, and the share of one core at 50 Hz.

Measured (issue 11, 48 vehicles, the code before and after alternated three times in one
queue): 2.85-3.38 ms a tick before, 1.82-2.36 ms after, a ratio of 0.64-0.71 (14-17 % of a
core against 9-12 %), the same 24303 detections (the same draws). Before, each report was
validated twice by pydantic, the covariance's check half the cost; now it is a copy of a
template validated once, and the datagram is assembled of checked parts.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

# benchmarks/protocol.py is named like the package: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import numpy as np  # noqa: E402

from infoswarm.domain.plan import Sensor  # noqa: E402
from protocol.messages import TargetEstimate  # noqa: E402
from sim_bridge.mock import MockFleet  # noqa: E402
from sim_bridge.sensing.driver import Assignment, SensorDriver  # noqa: E402
from sim_bridge.sensing.settings import SensingSettings  # noqa: E402

RATE_HZ = 50.0


def run(count: int, ticks: int) -> tuple[float, int]:
    """Seconds for ``ticks`` ticks, and the detections sent."""
    fleet = MockFleet(count=count, base_port=0)
    clock = [1000.0]
    try:
        lidars = max(1, count // 6)
        driver = SensorDriver(
            fleet.vehicles,
            [Assignment(i, Sensor.LIDAR if i < lidars else Sensor.CAMERA, 9)
             for i in range(count)],
            SensingSettings(),
            lambda: TargetEstimate(position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                                   stamp=clock[0]),
            wall=lambda: clock[0])
        for v in fleet.vehicles:
            frame_r, frame_t = driver._frame(v)  # ENU = R NED + t
            v.position = frame_r.T @ (np.array([-8.0, 0.0, 0.0]) - frame_t)
            v.yaw = np.pi / 2  # facing east (NED yaw)
        start = time.perf_counter()
        for k in range(ticks):
            clock[0] = 1000.0 + k / RATE_HZ
            driver.tick()
        took = time.perf_counter() - start
        driver.close()
        return took, driver.sent
    finally:
        fleet.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=48)
    ap.add_argument("--ticks", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    runs = [run(args.count, args.ticks) for _ in range(args.repeat)]
    took = statistics.median(t for t, _ in runs)
    sent = runs[0][1]
    print(f"{args.count} vehicles, {args.ticks} ticks at {RATE_HZ:g} Hz, {sent} detections "
          f"a repeat, median of {args.repeat}: {1e3 * took / args.ticks:.3f} ms a tick, "
          f"{1e6 * took / max(sent, 1):.1f} us a detection, "
          f"{100 * took / args.ticks * RATE_HZ:.1f} % of a core")


if __name__ == "__main__":
    main()
