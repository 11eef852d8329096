"""The fault matrix (issue 12): one mission per fault of the field, one row per fault.

    flock /tmp/infoswarm-heavy.lock .venv/bin/python benchmarks/faults.py [--rows NAME ...]

Each row flies a 4-UAV mission against mock vehicles (router, mock, companions as
processes; the ground service in this one), injects its fault 4 s into the tracking phase
(:mod:`gcs.faultdrill`), and prints what the architecture's failsafe table says should
happen and what did: the minimum separation (d_sep 2 m), whether every UAV stayed inside
the geofence, how long after the fault's end the formation was back (target: 10 s), the
commands neither acknowledged nor reported, the outcome, and the departures from the
formation the supervision reported. The separation is printed for the whole flight
(``sep m``, the assembly from the take-off points included: what the row is judged on) and
from the fault's start (``sep@f``). docs/faults.md has the last results.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

# Run as a file, this folder comes first on sys.path, and benchmarks/protocol.py and
# benchmarks/companion.py would shadow the packages of those names.
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from gcs.faultdrill import DrillResult, Fault, FaultStack, Inject, run_drill


def _shape(delay_s: float = 0.0, jitter_s: float = 0.0, rate_bps: float | None = None
           ) -> Inject:
    def inject(stack: FaultStack, victim: int) -> Callable[[], None]:
        p = stack.proxies["victim"]
        p.shape(delay_s, jitter_s, rate_bps)
        return lambda: p.shape()
    return inject


def _stall(name: str) -> Inject:
    def inject(stack: FaultStack, victim: int) -> Callable[[], None]:
        p = stack.proxies[name]
        p.stall(None)
        return p.heal
    return inject


def _router_restart(stack: FaultStack, victim: int) -> Callable[[], None]:
    stack.kill("router")
    return stack.start_router


def _companion_restart(stack: FaultStack, victim: int) -> Callable[[], None]:
    stack.kill(f"companion-{victim}", signal.SIGKILL)

    def restart() -> None:
        stack.start_companion(victim)
    return restart


def _mavlink_cut(stack: FaultStack, victim: int) -> Callable[[], None]:
    relay = stack.mavlink_cuts[victim]
    relay.cut(3600.0)  # until healed
    return relay.heal


def _nothing(stack: FaultStack, victim: int) -> Callable[[], None]:
    return lambda: None


ROWS: dict[str, tuple[Fault, Inject]] = {
    "delay": (Fault(
        "one UAV's link 200 +- 50 ms", proxied=("victim",), duration_s=10.0,
        expect="stays in formation: its neighbours' states arrive 0.2 s old (< 0.5 s stale)"),
        _shape(0.2, 0.05)),
    "64kbit": (Fault(
        "one UAV's link 64 kbit/s", proxied=("victim",), duration_s=10.0,
        expect="its link cannot carry the 50 Hz states: its target estimate goes stale, it "
        "extrapolates then holds; back in formation once the link is clean"),
        _shape(rate_bps=64_000)),
    "partition-uav": (Fault(
        "one UAV partitioned 5 s", proxied=("victim",),
        expect="target estimate stale: extrapolate 3 s, then hold; the ground loses it "
        "(status stale 3 s) and, after phases.replan.lost_after_s = 1 s, re-plans the others; "
        "healed: planned in again after back_after_s 2 s, min_interval_s 5 s after that"),
        _stall("victim")),
    "partition-uav-kept": (Fault(
        "one UAV partitioned 5 s, the plan kept (phases.replan.lost_after_s = 8)",
        proxied=("victim",), ground_overrides=("phases.replan.lost_after_s=8.0",),
        expect="as above, but the ground keeps it in the plan through the partition: "
        "told to rejoin once healed"),
        _stall("victim")),
    "partition-gcs": (Fault(
        "ground service partitioned 5 s", proxied=("gcs",),
        expect="every companion: ground gone -> keep station 5 s, target stale -> "
        "extrapolate then hold; healed: the ground tells them to rejoin"),
        _stall("gcs")),
    "router": (Fault(
        "router killed, restarted after 3 s", duration_s=3.0,
        expect="every link gone: companions keep station / hold; after the restart every "
        "session reconnects and the ground tells them to rejoin"),
        _router_restart),
    "gcs-restart": (Fault(
        "ground service killed, a new one resumes from its log after 5 s", restart_gcs=True,
        expect="companions: ground gone -> keep station 5 s, then hold; the new service "
        "serves the same plan, carries on tracking and tells the holding UAVs to rejoin"),
        _nothing),
    "companion": (Fault(
        "one companion killed (SIGKILL), restarted after 3 s", duration_s=3.0,
        expect="its vehicle holds by itself (PX4's offboard loss); the ground loses it "
        "(liveliness) and re-plans the others after lost_after_s 1 s; restarted, it fetches "
        "the plan, is planned back in after back_after_s 2 s and flies its new slot"),
        _companion_restart),
    "mavlink": (Fault(
        "one UAV's MAVLink link cut 3 s", proxied=("victim-mavlink",), duration_s=3.0,
        expect="autopilot link lost: the companion stops streaming and reports it (failsafe "
        "link_lost), its vehicle holds by itself; back, the operator's rule "
        "(link_regained_action = hold) holds it and the ground tells it to rejoin"),
        _mavlink_cut),
    "clock": (Fault(
        "ground computer's clock 2 s ahead", clock_offset_s=2.0, duration_s=5.0,
        expect="mission time (the router's clock) hides the skew: nothing dropped, the "
        "mission flies as on a clean network"),
        _nothing),
    "clock-uav": (Fault(
        "one companion's computer clock 2 s ahead", victim_clock_offset_s=2.0, duration_s=5.0,
        expect="its mission time is the router's clock less its measured offset (+2 s): "
        "nothing it sends is dropped as future, nothing it receives as stale"),
        _nothing),
    "gcs-gone-land": (Fault(
        "ground service killed for good (the default final action, land)", ground_gone=True,
        recovers=False, companion_overrides=("failsafe.ground_hold_s=5.0",),
        ground_overrides=("plan.allocation.threshold=-1000.0",),  # every UAV flies
        expect="every companion: ground gone -> keep station 5 s, hold 5 s, then land where it "
        "is, its column checked against every UAV it hears (their beacons, the ground's "
        "picture gone)"),
        _nothing),
    "gcs-gone-return": (Fault(
        "ground service killed for good, the final action return", ground_gone=True,
        recovers=False, companion_overrides=("failsafe.ground_hold_s=5.0",
                                             "failsafe.ground_final_action=return"),
        ground_overrides=("plan.allocation.threshold=-1000.0",),
        expect="every companion: ground gone -> keep station 5 s, hold 5 s, then home by the "
        "formation law, keeping its distance from every UAV it hears (their beacons), and "
        "land at its launch point"),
        _nothing),
    "offboard": (Fault(
        "autopilots demand a 1 s stream before offboard",
        mock_sets=("flight.offboard_entry_lead_s=1.0",), duration_s=5.0, max_refusals=1,
        expect="the companions keep streaming and retry with a longer lead: offboard on the "
        "second attempt, the mission flies"),
        _nothing),
}


def row_text(key: str, r: DrillResult) -> str:
    s = r.summary
    sep = "-" if r.min_separation_m is None else f"{r.min_separation_m:.2f}"
    sep_f = "-" if r.fault_separation_m is None else f"{r.fault_separation_m:.2f}"
    back = "-" if r.recovered_s is None else f"{r.recovered_s:.1f}"
    outcome = "-" if s is None else s.outcome
    if r.fault.ground_gone:  # no ground to end the mission: what the UAVs did
        outcome = f"{sum(r.down.values())}/{len(r.down)}down"
    left = "0" if s is None or not s.left_formation else (
        f"{len(s.left_formation)}@{r.reported_s:.1f}" if r.reported_s is not None
        else str(len(s.left_formation)))
    dead = [n for n, ok in r.alive.items() if not ok]
    log = "-" if r.log_gap_s is None else f"{'ok' if r.log_complete else 'NO'}{r.log_gap_s:4.1f}"
    return (f"{key:14} {'PASS' if r.ok else 'FAIL':4} {sep:>6} {sep_f:>6} "
            f"{'yes' if r.inside_geofence else 'NO':>5} {back:>6} "
            f"{r.commands:>4}/{r.unanswered:<3} {outcome:>8} {left:>6} {log:>6} "
            f"{','.join(dead) or '-':>8} {r.wall_s:6.0f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", nargs="+", choices=list(ROWS), default=list(ROWS))
    ap.add_argument("--out", type=Path, default=None, help="keep each row's logs here")
    ap.add_argument("--uavs", type=int, default=4, help="the swarm's size (default 4)")
    ap.add_argument("--companion-set", action="append", default=[], metavar="KEY=VALUE",
                    help="one more setting of every companion (e.g. rates.beacon_hz=0)")
    ap.add_argument("--sensors", action="store_true",
                    help="track on the simulated detections (default: the truth plus noise)")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    base = args.out or Path(tempfile.mkdtemp(prefix="faults-"))
    print("load average at the start: " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"{'row':14} {'ok':4} {'sep m':>6} {'sep@f':>6} {'fence':>5} {'back s':>6} "
          f"{'cmds/un':>8} {'outcome':>8} {'left@s':>6} {'log':>6} {'dead':>8} {'wall s':>6}",
          flush=True)
    results = []
    for key in args.rows:
        fault, inject = ROWS[key]
        if args.companion_set:
            fault = replace(fault, companion_overrides=(*fault.companion_overrides,
                                                        *args.companion_set))
        r = run_drill(fault, inject, base / key, uavs=args.uavs, sensors=args.sensors)
        results.append((key, r))
        print(row_text(key, r), flush=True)
    print("\nload average at the end: " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print()
    for key, r in results:
        s = r.summary
        print(f"{key}: {r.fault.name}")
        print(f"  expected: {r.fault.expect}")
        what = [] if s is None else [*s.reasons(), *s.left_formation[1:3]]
        if r.fault.ground_gone:  # no ground, no mission to end: what the UAVs did
            what = [f"{sum(r.down.values())} of {len(r.down)} UAVs landed and disarmed"]
        if r.error:
            what.insert(0, r.error)
        print(f"  happened: {'; '.join(what) or 'as expected, no departure, mission done'}")
        if r.fault.victim_clock_offset_s or r.fault.clock_offset_s:
            print("  clock offsets measured per UAV (s): "
                  + ", ".join(f"{u}: {o:+.3f}" for u, o in sorted(r.clock_offsets.items()))
                  + "; messages dropped per UAV: "
                  + ", ".join(f"{u}: {n}" for u, n in sorted(r.drops.items())))
        if any(r.refusals.values()):
            print("  autopilot refusals per UAV: "
                  + ", ".join(f"{u}: {n}" for u, n in sorted(r.refusals.items())))
        if s is not None and s.notices:
            print(f"  notices: {len(s.notices)}, e.g. " + " | ".join(s.notices[-3:]))
    print(f"\nlogs: {base}")


if __name__ == "__main__":
    main()
