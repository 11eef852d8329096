"""The companion's status message put together (companion.status): the failsafe it names,
its counters, their bound."""

from __future__ import annotations

from companion.failsafe import Failsafe
from companion.link.base import FlightMode, LandedState, Telemetry
from companion.status import (
    FAILSAFE_ORDER,
    MAX_COUNTERS,
    status_counters,
    uav_status,
    worst_failsafe,
)
from protocol.messages import Lifecycle, UavStatus


def test_the_most_severe_active_failsafe_is_named() -> None:
    assert worst_failsafe(set()) is Failsafe.NONE
    assert worst_failsafe({Failsafe.NEIGHBOUR_STALE, Failsafe.GCS_LOST}) is Failsafe.GCS_LOST
    assert worst_failsafe(set(FAILSAFE_ORDER)) is Failsafe.PILOT_OVERRIDE
    assert set(FAILSAFE_ORDER) == set(Failsafe) - {Failsafe.NONE}  # none left unranked


def test_counters_merge_in_order_with_the_latency_and_keep_the_schemas_bound() -> None:
    got = status_counters([{"a": 1, "b": 2}, {"b": 5}], [0.001 * k for k in range(1, 101)])
    assert got["a"] == 1 and got["b"] == 5  # a later part's name wins
    assert got["latency_p50_us"] == 50500 and got["latency_p99_us"] == 99010
    assert "latency_p50_us" not in status_counters([{"a": 1}], [])
    many = status_counters([{f"c{k:03d}": k for k in range(100)}], [])
    assert len(many) == MAX_COUNTERS and min(many) == "c000" and max(many) == "c063"
    assert len(many) <= UavStatus.model_fields["counters"].metadata[0].max_length


def telemetry(heard_at: float | None) -> Telemetry:
    return Telemetry(system_id=1, heartbeat_at=heard_at, heard_at=heard_at, fix=None,
                     yaw_ned=None, mode=FlightMode.OFFBOARD, custom_mode=0, armed=True,
                     landed=LandedState.IN_AIR, messages=10, bad_data=0)


def test_the_status_says_the_links_age_from_its_last_message() -> None:
    tel = telemetry(10.0)
    s = uav_status(3, None, Lifecycle.IN_FORMATION, tel, 10.25, {Failsafe.TARGET_LOST},
                   "p1", None, {"x": 1})
    assert (s.uav_id, s.mode, s.armed, s.failsafe, s.plan_id) == (
        3, tel.mode.value, True, Failsafe.TARGET_LOST, "p1")
    assert s.link_age_s == 0.25 and s.counters == {"x": 1}
    never = uav_status(3, None, Lifecycle.READY, telemetry(None), 1.0, set(), None, None, {})
    assert never.link_age_s is None and never.failsafe is Failsafe.NONE
