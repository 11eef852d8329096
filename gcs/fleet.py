"""The registry of UAVs online, fed from Zenoh's threads, read by the mission loop.

A UAV is *online* while its companion's liveliness token is up and its status is fresh.
Its sensor comes from its status (the companion knows what it carries); its position from
its state messages, and the rate of its control loop from their stamps (a companion puts
its state once a tick). :meth:`FleetRegistry.views` derives what the mission state machine
needs (:class:`gcs.mission.UavView`); :meth:`FleetRegistry.online` what the planner and
the slot assignment need (:class:`gcs.assignment.OnlineUav`).
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from gcs.assignment import OnlineUav
from gcs.mission import UavView
from gcs.summary import CONTROL_PERIOD_S
from infoswarm.domain.plan import Plan, Sensor
from protocol.messages import Lifecycle, UavState, UavStatus

AIRBORNE_STEADY = frozenset({Lifecycle.HOLDING, Lifecycle.IN_FORMATION})
ON_GROUND = frozenset({Lifecycle.READY, Lifecycle.LANDED, Lifecycle.WAITING_FOR_LINK})

RATE_WINDOW_S = 1.0
"""A UAV's loop rate is the states it stamped over about this long, the newest last."""

LOOP_SILENT_S = 0.5
"""A UAV heard from no state for this long (the companions' ``neighbour_stale_s``) has a
loop rate of 0 here, whatever its last second was."""

SLOW_LOOP_HZ = 0.9 / CONTROL_PERIOD_S
"""Under this, 90 % of the control rate (45 Hz), the operator's views show a UAV's loop as
slow: its ticks come late (a starved companion computer, or host of companions)."""


@dataclass(frozen=True)
class UavRecord:
    uav_id: int
    alive: bool = False
    alive_since: float | None = None
    state: UavState | None = None
    state_rx: float | None = None  # when the ground service received it (its clock)
    status: UavStatus | None = None
    status_rx: float | None = None
    loop_hz: float | None = None  # its states a second over the last RATE_WINDOW_S

    @property
    def sensor(self) -> Sensor | None:
        return None if self.status is None else self.status.sensor

    def status_age(self, now: float) -> float | None:
        return None if self.status_rx is None else now - self.status_rx

    def state_age(self, now: float) -> float | None:
        return None if self.state_rx is None else now - self.state_rx

    def loop_rate(self, now: float) -> float | None:
        """Its loop's rate as seen at ``now``: ``loop_hz``, or 0 once its states stopped
        for ``LOOP_SILENT_S``; None before a rate is known."""
        age = self.state_age(now)
        if self.loop_hz is None or age is None:
            return None
        return 0.0 if age > LOOP_SILENT_S else self.loop_hz


class FleetRegistry:
    """What the ground service knows of each UAV; every method is thread-safe."""

    def __init__(self, status_timeout_s: float = 3.0) -> None:
        self.status_timeout_s = status_timeout_s
        self._lock = threading.Lock()
        self._uavs: dict[int, UavRecord] = {}
        self._stamps: dict[int, deque[float]] = {}  # each UAV's last RATE_WINDOW_S of stamps

    def _update(self, uav_id: int, **changes: object) -> None:
        with self._lock:
            rec = self._uavs.get(uav_id, UavRecord(uav_id))
            self._uavs[uav_id] = replace(rec, **changes)  # type: ignore[arg-type]

    def on_alive(self, uav_id: int, alive: bool, now: float) -> None:
        self._update(uav_id, alive=alive, alive_since=now if alive else None)

    def on_state(self, state: UavState, now: float) -> None:
        with self._lock:
            stamps = self._stamps.setdefault(state.uav_id, deque())
            if not stamps or state.stamp > stamps[-1]:
                stamps.append(state.stamp)
                while state.stamp - stamps[0] > RATE_WINDOW_S:
                    stamps.popleft()
            span = stamps[-1] - stamps[0]
            rate = (len(stamps) - 1) / span if span > 0.5 * RATE_WINDOW_S else None
            rec = self._uavs.get(state.uav_id) or UavRecord(state.uav_id)
            self._uavs[state.uav_id] = replace(rec, state=state, state_rx=now, loop_hz=rate)

    def on_status(self, status: UavStatus, now: float) -> None:
        self._update(status.uav_id, status=status, status_rx=now)

    def snapshot(self) -> dict[int, UavRecord]:
        with self._lock:
            return dict(self._uavs)

    def is_online(self, rec: UavRecord, now: float) -> bool:
        age = rec.status_age(now)
        return rec.alive and age is not None and age <= self.status_timeout_s

    def online(self, now: float) -> list[OnlineUav]:
        """UAVs that can be given a slot: online, with a known sensor and position."""
        out = []
        for rec in self.snapshot().values():
            if self.is_online(rec, now) and rec.sensor is not None and rec.state is not None:
                out.append(OnlineUav(rec.uav_id, rec.sensor, rec.state.position))
        return sorted(out, key=lambda u: u.uav_id)

    def views(
        self, now: float, plan: Plan | None, target_at: npt.NDArray[np.float64] | None
    ) -> dict[int, UavView]:
        """The mission's view of each UAV; slot errors about ``target_at`` (ENU, m), or
        about the plan's own target if it is anchored (the landing formation)."""
        if plan is not None and plan.anchored:
            target_at = np.asarray(plan.target, dtype=np.float64)
        slots = {} if plan is None else {
            s.uav_id: np.asarray(s.offset) for s in plan.slots if s.uav_id is not None
        }
        out: dict[int, UavView] = {}
        for uid, rec in self.snapshot().items():
            st = rec.status
            lifecycle = None if st is None else st.lifecycle
            armed = bool(st is not None and st.armed)
            error = None
            if rec.state is not None and target_at is not None and uid in slots:
                error = float(np.linalg.norm(
                    np.asarray(rec.state.position) - (target_at + slots[uid])
                ))
            out[uid] = UavView(
                uav_id=uid,
                online=self.is_online(rec, now),
                lifecycle=lifecycle,
                armed=armed,
                landed=lifecycle in ON_GROUND if lifecycle is not None else True,
                at_altitude=armed and lifecycle in AIRBORNE_STEADY,
                slot_error_m=error,
                plannable=rec.sensor is not None and rec.state is not None,
                position=None if rec.state is None else rec.state.position,
            )
        return out
