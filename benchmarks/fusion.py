"""Fusion speed: one detection update, and the ground fusing 48 UAVs x 30 Hz.

    .venv/bin/python benchmarks/fusion.py [--seconds S] [--repeat R]

1. Per detection update (target: median at most 50 us): ``Fuser.apply`` on a converged
   track of the 6-UAV formation (5 cameras, 1 LiDAR at 6 m), for camera and LiDAR
   detections, each call timed alone; beside it its parts (prediction, linearisation on
   the planner's sensor model, innovation and update) and the textbook update (full H,
   explicit inverse, Joseph form) that the fast one is tested against.
2. Through :class:`DetectionTracker`: ``add`` then ``estimate`` per detection (the reorder
   window's buffer and snapshots on top; the estimate applies the held detection).
3. The ground's load for 48 camera UAVs at 30 Hz (1440 detections/s; target < 25% of one
   core): S seconds of detections as wire JSON, each decoded by
   ``Detection.model_validate_json`` and added (received 20 ms after exposure plus a
   uniform jitter, which reorders them: each re-applies the held ones stamped after it), with the
   estimate read at the mission loop's 10 Hz; CPU seconds (``time.process_time``) over
   simulated seconds, and the decode's share of it.

Prints medians (and the spread over R repeats of part 3). Times on a shared machine are
noisy: run it a few times and compare medians.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

import numpy as np

from gcs.planning.settings import CameraSettings
from gcs.tracking import DetectionTracker, FusionSettings, ekf
from gcs.tracking.fusion import NO_TRACK, FilterState, Fuser
from gcs.tracking.synthetic import simulate
from infoswarm.domain.detection import Detection
from infoswarm.domain.plan import Sensor


def ring(n: int, radius: float = 6.0, height: float = 2.0) -> np.ndarray:
    az = 2 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(az), radius * np.sin(az), np.full(n, height)], axis=1)


def per_call_us(fn: Callable[[], object], n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        fn()
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1e3


def part1(n: int) -> None:
    kinds = [Sensor.CAMERA] * 5 + [Sensor.LIDAR]
    scen = simulate(ring(6), kinds, duration_s=6.0, rng=np.random.default_rng(0))
    fuser = Fuser(FusionSettings(), CameraSettings())
    state: FilterState = NO_TRACK
    warm = [d for d in scen.detections if d.exposure_unix - scen.detections[0].exposure_unix < 3]
    for d in warm:
        state, _ = fuser.apply(state, d)
    assert state.x is not None and state.p is not None
    x, p = state.x, state.p
    cam = CameraSettings()
    print("1. per detection update on a converged track (median of single calls, us)")
    for kind in (Sensor.CAMERA, Sensor.LIDAR):
        dets = [d for d in scen.detections[len(warm):] if d.sensor is kind]
        it = iter(dets * (n // len(dets) + 1))

        def apply_one(it: object = it) -> object:
            return fuser.apply(state, next(it))  # type: ignore[call-overload]

        det = dets[0]
        obs = ekf.linearise(det, x[:3], cam)
        assert obs is not None
        pht, sinv, _ = ekf.innovation(p, obs)
        parts = {
            "apply (predict + linearise + gate + update)": per_call_us(apply_one, n),
            "  predict": per_call_us(lambda: ekf.predict(x, p, 0.033, 0.01), n),
            "  linearise (planner's h and J)": per_call_us(
                lambda det=det: ekf.linearise(det, x[:3], cam), n),
            "  innovation + gate": per_call_us(lambda obs=obs: ekf.innovation(p, obs), n),
            "  update": per_call_us(
                lambda obs=obs, pht=pht, sinv=sinv: ekf.update(x, p, obs, pht, sinv), n),
            "  textbook update (full H, inv, Joseph), for comparison": per_call_us(
                lambda obs=obs: ekf.update_reference(x, p, obs), n),
        }
        print(f"   {kind.value}:")
        for name, us in parts.items():
            print(f"     {name:58s} {us:7.1f}")


def part2(n: int) -> None:
    kinds = [Sensor.CAMERA] * 5 + [Sensor.LIDAR]
    scen = simulate(ring(6), kinds, duration_s=n / 150.0 + 1.0, rng=np.random.default_rng(1))
    tr = DetectionTracker()
    times = []
    for d in scen.detections:
        t0 = time.perf_counter_ns()
        tr.add(d, d.exposure_unix + 0.02)
        tr.estimate(d.exposure_unix + 0.02)  # applies it (held ones are applied lazily)
        times.append(time.perf_counter_ns() - t0)
    print("2. DetectionTracker.add + estimate, in order, received 20 ms late (median, us): "
          f"{statistics.median(times[200:]) / 1e3:.1f}   counters {tr.counters}")


def part3(seconds: float, repeat: int, jitter_s: float) -> None:
    n_uav = 48
    rng = np.random.default_rng(2)
    phases = list(rng.uniform(0, 1 / 30, n_uav))
    scen = simulate(ring(n_uav, radius=8.0), [Sensor.CAMERA] * n_uav, duration_s=seconds + 2.0,
                    rng=rng, phases_s=phases)
    delay = 0.02 + rng.uniform(0.0, jitter_s, len(scen.detections))
    wire = sorted(((d.model_dump_json().encode(), d.exposure_unix + dl)
                   for d, dl in zip(scen.detections, delay, strict=True)), key=lambda w: w[1])
    t_first = scen.detections[0].exposure_unix
    warm = [w for w in wire if w[1] - t_first < 2.0]
    timed = wire[len(warm):]
    sim_s = timed[-1][1] - timed[0][1]
    fractions, decode_shares = [], []
    for _ in range(repeat):
        tr = DetectionTracker()
        for raw, rx in warm:
            tr.add(Detection.model_validate_json(raw), rx)
        next_loop = timed[0][1]
        c0 = time.process_time()
        for raw, rx in timed:
            tr.add(Detection.model_validate_json(raw), rx)
            if rx >= next_loop:  # the mission loop reads the estimate at 10 Hz
                tr.advance(rx)
                tr.estimate(rx)
                next_loop += 0.1
        cpu = time.process_time() - c0
        c0 = time.process_time()
        for raw, _ in timed:
            Detection.model_validate_json(raw)
        decode = time.process_time() - c0
        fractions.append(cpu / sim_s)
        decode_shares.append(decode / cpu)
        assert tr.live
    rate = len(timed) / sim_s
    print(f"3. 48 camera UAVs x 30 Hz, p_d 0.95: {rate:.0f} detections/s over {sim_s:.1f} s, "
          f"received 20 ms + U(0, {jitter_s * 1e3:.0f} ms) after exposure "
          f"(reordered: {tr.counters.reordered / len(wire):.0%})")
    print(f"   CPU per simulated second (decode + fuse + 10 Hz estimate), fraction of a core: "
          f"median {statistics.median(fractions):.3f}, runs "
          + ", ".join(f"{f:.3f}" for f in fractions))
    print(f"   of which decode (model_validate_json): median "
          f"{statistics.median(decode_shares):.0%}")
    print(f"   per detection: {statistics.median(fractions) / rate * 1e6:.1f} us")
    print(f"   scaled to 1440 detections/s: "
          f"{statistics.median(fractions) / rate * 1440:.3f} of a core")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=3000, help="timed calls per figure of part 1")
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds of part 3")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of part 3")
    ap.add_argument("--jitter", type=float, nargs="*", default=[0.0, 0.01, 0.05],
                    help="receive-delay jitters of part 3, s (each a run)")
    a = ap.parse_args()
    part1(a.calls)
    part2(a.calls)
    for j in a.jitter:
        part3(a.seconds, a.repeat, j)


if __name__ == "__main__":
    main()
