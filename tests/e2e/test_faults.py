"""Two rows of the fault matrix (benchmarks/faults.py) as tests. One UAV's Zenoh link
partitioned for 5 s while the mission tracks, through the user-space fault proxy, on the
whole stack (router, mock vehicles and companions as processes). What the failsafe table
says: its target estimate goes stale (extrapolate, then hold), the ground loses it; once
healed it is told to rejoin and is back in formation within 10 s; no pair closer than
d_sep, nobody outside the geofence, every command answered or reported, the mission done.
And one UAV's MAVLink link cut for 3 s (a UDP relay between its vehicle and its companion):
the companion stops and reports link_lost, holds once the link is back, and rejoins."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.faultdrill import Fault, FaultStack, run_drill


def partition(stack: FaultStack, victim: int):  # type: ignore[no-untyped-def]
    proxy = stack.proxies["victim"]
    proxy.stall(None)
    return proxy.heal


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_one_uav_partitioned_for_5_s_holds_then_rejoins(tmp_path: Path) -> None:
    # the ground keeps it in the plan through the partition (fleet change would plan it out
    # after 1 s and in again only 15 s later: benchmarks/faults.py, row partition-uav)
    fault = Fault("one UAV partitioned 5 s", proxied=("victim",), duration_s=5.0,
                  expect="extrapolate, hold, rejoin",
                  ground_overrides=("phases.replan.lost_after_s=8.0",))
    r = run_drill(fault, partition, tmp_path, uavs=3, track_s=25.0)
    s = r.summary
    assert r.error is None, r.error
    assert s is not None and s.outcome == "success", s and s.reasons()
    assert r.min_separation_m is not None and r.min_separation_m >= 2.0
    assert r.inside_geofence and r.unanswered == 0
    assert all(r.alive.values()), r.alive
    assert r.recovered_s is not None and r.recovered_s <= 10.0, r.recovered_s
    # the supervision saw it leave (and the summary says so), the victim and nobody else
    assert s.left_formation and all(f"UAV {r.victim} " in d for d in s.left_formation)


def cut_mavlink(stack: FaultStack, victim: int):  # type: ignore[no-untyped-def]
    relay = stack.mavlink_cuts[victim]
    relay.cut(3600.0)
    return relay.heal


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_one_uavs_mavlink_cut_for_3_s_stops_holds_then_rejoins(tmp_path: Path) -> None:
    # the matrix's row "mavlink": a relay between the mock vehicle and its companion drops
    # every datagram both ways; the companion reports link_lost and stops streaming, back
    # it holds (link_regained_action = hold) and the ground tells it to rejoin
    fault = Fault("one UAV's MAVLink link cut 3 s", proxied=("victim-mavlink",),
                  duration_s=3.0, expect="stop, report, hold when back, rejoin")
    r = run_drill(fault, cut_mavlink, tmp_path, uavs=3, track_s=25.0)
    s = r.summary
    assert r.error is None, r.error
    assert s is not None and s.outcome == "success", s and s.reasons()
    assert r.min_separation_m is not None and r.min_separation_m >= r.d_sep_m
    assert r.inside_geofence and r.unanswered == 0
    assert all(r.alive.values()), r.alive
    assert r.recovered_s is not None and r.recovered_s <= 10.0, r.recovered_s
    # the companion reported it
    assert f"uav {r.victim}: link_lost" in s.failsafes_seen, s.failsafes_seen
    assert s.left_formation and all(f"UAV {r.victim} " in d for d in s.left_formation)
