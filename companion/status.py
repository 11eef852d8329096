"""A companion's status message (``UavStatus``, at ``status_hz`` and on every lifecycle
transition): its lifecycle, the autopilot's mode, the most severe failsafe, the plan it
flies, its clock's offset, and the counters of its parts, put together (no I/O, no clock:
the daemon hands in what its parts say)."""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping, Sequence

from companion.failsafe import Failsafe
from companion.latency import percentiles
from companion.link.base import Telemetry
from infoswarm.domain.plan import Sensor
from protocol.messages import Lifecycle, UavStatus

FAILSAFE_ORDER = (
    Failsafe.PILOT_OVERRIDE, Failsafe.LINK_LOST, Failsafe.GCS_LOST, Failsafe.TARGET_LOST,
    Failsafe.NEIGHBOUR_STALE,
)
"""Most severe first: the one a status names when several are active."""

MAX_COUNTERS = 64  # UavStatus.counters' bound: the first 64 by name


def worst_failsafe(active: Collection[Failsafe]) -> Failsafe:
    """The most severe of ``active`` (:data:`FAILSAFE_ORDER`), or ``NONE``."""
    for fs in FAILSAFE_ORDER:
        if fs in active:
            return fs
    return Failsafe.NONE


def status_counters(parts: Iterable[Mapping[str, int]],
                    latency_s: Sequence[float]) -> dict[str, int]:
    """The counters of every part (a later part's name wins), with the position-to-setpoint
    latency's p50 and p99 (us) over ``latency_s``, the first :data:`MAX_COUNTERS` by name."""
    counters: dict[str, int] = {}
    for part in parts:
        counters.update(part)
    if latency_s:
        p50, p99 = percentiles(latency_s, (50.0, 99.0))
        counters["latency_p50_us"] = max(0, round(p50 * 1e6))
        counters["latency_p99_us"] = max(0, round(p99 * 1e6))
    return dict(sorted(counters.items())[:MAX_COUNTERS])


def uav_status(uav_id: int, sensor: Sensor | None, lifecycle: Lifecycle, tel: Telemetry,
               now: float, active: Collection[Failsafe], plan_id: str | None,
               clock_offset_s: float | None, counters: dict[str, int]) -> UavStatus:
    """The status of UAV ``uav_id`` at ``now`` (the clock of ``tel.heard_at``)."""
    return UavStatus(
        uav_id=uav_id,
        sensor=sensor,
        lifecycle=lifecycle,
        mode=tel.mode.value,
        armed=tel.armed,
        link_age_s=None if tel.heard_at is None else max(0.0, now - tel.heard_at),
        failsafe=worst_failsafe(active),
        plan_id=plan_id,
        clock_offset_s=clock_offset_s,
        counters=counters,
    )
