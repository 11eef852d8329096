"""Wire speed: the encoding (JSON against msgpack) and a UAV state over loopback Zenoh.

    .venv/bin/python benchmarks/protocol.py [--samples N] [--rate HZ] [--uavs M]

1. Encode and decode alone, per message, for the UAV state (the 50 Hz message) and a plan
   of M slots: JSON through pydantic-core (the project's encoding) against msgpack (the
   model dumped to a dict, packed; unpacked, validated). msgpack is not a dependency: that
   half is skipped unless it is installed (``pip install msgpack``).
2. The receive rules on top of decoding (what every subscriber pays).
3. Encode + publish + decode of a UavState between two Zenoh peer sessions on
   tcp/127.0.0.1: from before the envelope is built to after the subscriber's receive
   rules accepted it, at the given rate; in one process (one monotonic clock), then with
   the publisher in a child process (the wall clock, shared on one machine).

Prints medians and p99 in microseconds. Times on a shared machine are noisy: run it a
few times and compare medians.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

# This script is named like the package it measures: run as a file, its own folder comes
# first on sys.path and would shadow the package. Take it off before importing.
if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from pydantic import BaseModel

from infoswarm.domain.plan import Plan
from protocol.encoding import decode, encode
from protocol.keys import GCS, MissionKeys, uav_sender
from protocol.messages import Envelope, Header, PlanMessage, UavState
from protocol.receive import Received, ReceiveRules
from protocol.testing import LoopbackNet, wait_for
from protocol.transport import Qos, Transport
from protocol.zenoh_settings import ZenohSettings

KEYS = MissionKeys("bench")


def percentile(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def per_call_us(fn: Callable[[], object], n: int) -> tuple[float, float]:
    """Median and p99 of ``n`` calls, microseconds (after 200 warm-up calls)."""
    for _ in range(200):
        fn()
    runs = []
    clock = time.perf_counter_ns
    for _ in range(n):
        t = clock()
        fn()
        runs.append((clock() - t) / 1e3)
    runs.sort()
    return statistics.median(runs), percentile(runs, 0.99)


def sample_state(stamp: float) -> UavState:
    return UavState(uav_id=3, position=(12.345678, -45.678901, 30.123456),
                    velocity=(1.234567, -0.345678, 0.012345), yaw=-2.345678, stamp=stamp)


def sample_plan(m: int) -> PlanMessage:
    plan = Plan.model_validate({
        "plan_id": "bench", "created_unix": 1_765_000_000.0, "variant": "refined",
        "target": (0.0, 0.0, 10.0),
        "slots": [{"index": i, "sensor": "camera" if i % 2 else "lidar",
                   "offset": (10.123456 * i, -7.654321, 3.141592), "uav_id": i}
                  for i in range(m)],
        "edges": [(i, i + 1) for i in range(m - 1)], "leader": 0,
        "figures": {"logdet_f": 20.123456, "objective_j": 15.654321, "gamma": 0.812345,
                    "sinr_mean_db": 31.234567, "sinr_min_db": 25.345678,
                    "sinr_floor_met": True},
    })
    return PlanMessage(plan=plan)


def envelope(body: BaseModel, sender: str, seq: int = 1) -> Envelope[Any]:
    header = Header(schema_version=1, sender=sender, boot="0123456789abcdef", seq=seq,
                    stamp=time.time())
    model: Any = Envelope[type(body)]  # type: ignore[misc]  # parametrised at run time
    return cast(Envelope[Any], model(header=header, body=body))


def encodings(message: Envelope[Any], n: int) -> list[tuple[str, float, float, float, float, int]]:
    """(name, encode median, p99, decode median, p99, bytes) per encoding."""
    model = type(message)
    json_bytes = encode(message)
    rows = [("json (pydantic-core)", *per_call_us(lambda: encode(message), n),
             *per_call_us(lambda: decode(model, json_bytes), n), len(json_bytes))]
    try:
        import msgpack  # type: ignore[import-not-found]
    except ImportError:
        return rows
    packed = msgpack.packb(message.model_dump())
    assert model.model_validate(msgpack.unpackb(packed)) == message  # same message back
    rows.append(("msgpack (dict in between)",
                 *per_call_us(lambda: msgpack.packb(message.model_dump()), n),
                 *per_call_us(lambda: model.model_validate(msgpack.unpackb(packed)), n),
                 len(packed)))
    return rows


def loopback(samples: int, rate_hz: float) -> tuple[float, float, int]:
    """Median and p99 of put-to-accepted latency, microseconds, and messages lost."""
    net = LoopbackNet(KEYS)
    try:
        gcs = net.listener(GCS)
        uav = net.connector(uav_sender(3))
        arrived: dict[float, int] = {}

        def on_state(r: Received[UavState]) -> None:
            arrived[r.body.stamp] = time.perf_counter_ns()

        gcs.subscribe(KEYS.state(3), UavState, on_state)
        pub = uav.publisher(KEYS.state(3), UavState, Qos.STREAM)
        wait_for(lambda: arrived, every=lambda: pub.put(sample_state(time.time())))
        arrived.clear()
        period = 1.0 / rate_hz
        sent: dict[float, int] = {}
        next_at = time.perf_counter()
        for _ in range(samples):
            body = sample_state(time.time())
            sent[body.stamp] = time.perf_counter_ns()
            pub.put(body)
            next_at += period
            time.sleep(max(0.0, next_at - time.perf_counter()))
        wait_for(lambda: len(arrived) >= samples, timeout=2.0 + 10 * period) if samples else None
    except TimeoutError:
        pass
    finally:
        net.close_all()
    lat = sorted((arrived[s] - t) / 1e3 for s, t in sent.items() if s in arrived)
    return statistics.median(lat), percentile(lat, 0.99), samples - len(lat)


def publish_states(endpoint: str, samples: int, rate_hz: float) -> None:
    """The publishing half of the two-process run (a child process): UavStates stamped
    with the wall clock just before each put."""
    settings = ZenohSettings(connect=(endpoint,))
    with Transport.open(settings, KEYS, uav_sender(3)) as uav:
        pub = uav.publisher(KEYS.state(3), UavState, Qos.STREAM)
        if not pub.wait_matched(10.0):
            raise SystemExit("no subscriber")
        period = 1.0 / rate_hz
        next_at = time.perf_counter()
        for _ in range(samples):
            pub.put(sample_state(time.time()))
            next_at += period
            time.sleep(max(0.0, next_at - time.perf_counter()))


def two_processes(samples: int, rate_hz: float) -> tuple[float, float, int]:
    """As :func:`loopback`, the publisher in a child process (wall clock on both sides)."""
    net = LoopbackNet(KEYS)
    lat: list[float] = []
    try:
        gcs = net.listener(GCS)
        gcs.subscribe(KEYS.state(3), UavState,
                      lambda r: lat.append((time.time() - r.body.stamp) * 1e6))
        subprocess.run(
            [sys.executable, __file__, "--publish-to", net.endpoint,
             "--samples", str(samples), "--rate", str(rate_hz)],
            check=True, timeout=60 + 2 * samples / rate_hz,
        )
        with contextlib.suppress(TimeoutError):
            wait_for(lambda: len(lat) >= samples, timeout=2.0)
    finally:
        net.close_all()
    lat.sort()
    return statistics.median(lat), percentile(lat, 0.99), samples - len(lat)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000, help="loopback messages")
    parser.add_argument("--rate", type=float, default=50.0, help="loopback rate, Hz (control rate)")
    parser.add_argument("--calls", type=int, default=5000, help="encode/decode calls")
    parser.add_argument("--uavs", type=int, default=10, help="slots in the sample plan")
    parser.add_argument("--publish-to", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publish_to:
        publish_states(args.publish_to, args.samples, args.rate)
        return

    print("1. encode / decode alone (microseconds per message)")
    print(f"{'message':<22}{'encoding':<28}{'enc med':>9}{'enc p99':>9}"
          f"{'dec med':>9}{'dec p99':>9}{'bytes':>8}")
    cases = [("UavState", envelope(sample_state(time.time()), "uav/3")),
             (f"plan, {args.uavs} slots", envelope(sample_plan(args.uavs), GCS))]
    for name, message in cases:
        for row in encodings(message, args.calls):
            print(f"{name:<22}{row[0]:<28}{row[1]:>9.1f}{row[2]:>9.1f}"
                  f"{row[3]:>9.1f}{row[4]:>9.1f}{row[5]:>8d}")

    print("\n2. receive rules (decode + validate + sender, time and replay checks)")
    rules = ReceiveRules(KEYS, UavState)
    payloads = iter([encode(envelope(sample_state(time.time()), "uav/3", seq))
                     for seq in range(args.calls + 200)])
    key = KEYS.state(3)
    med, p99 = per_call_us(lambda: rules.accept(key, next(payloads)), args.calls)
    assert rules.accepted == args.calls + 200, rules.dropped
    print(f"UavState accepted: median {med:.1f} us, p99 {p99:.1f} us")

    print(f"\n3. encode + publish + decode over loopback Zenoh, {args.samples} UavStates "
          f"at {args.rate:g} Hz (issue 5: report the median and p99)")
    med, p99, lost = loopback(args.samples, args.rate)
    print(f"one process:   median {med:.0f} us, p99 {p99:.0f} us, lost {lost} of {args.samples}")
    med, p99, lost = two_processes(args.samples, args.rate)
    print(f"two processes: median {med:.0f} us, p99 {p99:.0f} us, lost {lost} of {args.samples}")


if __name__ == "__main__":
    main()
