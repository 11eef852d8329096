"""What the console shows, as one JSON-ready frame: a pure function of :class:`ConsoleInput`.

The live feed (:mod:`gcs.console.live`, from the ground service) and the replay
(:mod:`gcs.console.replay`, from a mission log) both build a :class:`ConsoleInput` and
hand it to :func:`build_frame`, so a replayed mission looks exactly as it did live.
The figures are the planner's own (:mod:`gcs.planning`): the plan's log det F, Gamma and
minimum SINR beside the same functions evaluated where the UAVs are now.

Frame (``v`` 1), every position ENU metres in the mission frame::

    {"v": 1, "mode": "live"|"replay", "mission", "t", "t0", "phase",
     "origin": {"lat_deg", "lon_deg", "alt_m"} | null,
     "target": {"p", "v", "cov_xy": [[xx, xy], [xy, yy]], "sigma_z"} | null,
     "truth": [x, y, z] | null,
     "uavs": [{"id", "sensor", "p", "yaw", "online", "lifecycle", "mode", "armed",
               "link_age", "loop", "failsafe", "slot", "slot_p", "err", "sinr"}],
     "links": [[uav_a, uav_b, sinr_db]], "sinr_floor_db", "loop_told_hz",
     "fov": {"camera": [hfov_deg, range_m], "lidar": [...]},
     "plan": {"id", "variant", "planned": {...}, "achieved": {...} | null} | null,
     "events": [[t, phase, reason]], "notices": [[t, phase, reason]]}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.fleet import SLOW_LOOP_HZ, UavRecord
from gcs.mission import Event
from gcs.planning.comms import link_sinr, plan_sinr, received_power, squared_distances
from gcs.planning.coverage import gamma, sensor_fov
from gcs.planning.figures import formation_logdet
from gcs.planning.sensors import CAMERA, LIDAR
from gcs.planning.settings import PlanSettings
from infoswarm.domain.plan import Plan, Sensor
from protocol.messages import GeodeticOrigin

FRAME_VERSION = 1
NOTICES_SHOWN = 50  # the latest notices in each frame (the mission log has them all)

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TargetView:
    position: Array  # (3,)
    velocity: Array  # (3,)
    covariance: Array  # (3, 3) position block, m^2


@dataclass(frozen=True)
class ConsoleInput:
    mode: str  # "live" or "replay"
    mission: str
    now: float
    started: float
    phase: str
    origin: GeodeticOrigin | None
    plan: Plan | None
    plan_settings: PlanSettings  # the settings the plan was made with (prior, sensors, comms)
    target: TargetView | None
    truth: tuple[float, float, float] | None
    uavs: Mapping[int, UavRecord]
    online: Mapping[int, bool]
    events: tuple[Event, ...]
    notices: tuple[Event, ...]


def _r(x: float, nd: int = 2) -> float | None:
    return round(x, nd) if math.isfinite(x) else None


def _vec(v: Any, nd: int = 2) -> list[float | None]:
    return [_r(float(x), nd) for x in v]


def _sensor_code(s: Sensor) -> int:
    return LIDAR if s is Sensor.LIDAR else CAMERA


def achieved_figures(plan: Plan, s: PlanSettings, target: Array,
                     positions: Mapping[int, Array]) -> dict[str, float | None] | None:
    """The plan's figures evaluated where its UAVs are now (None: a slot's UAV unknown)."""
    ids = [slot.uav_id for slot in plan.slots]
    if any(i is None or i not in positions for i in ids):
        return None
    pos = np.array([positions[i] for i in ids if i is not None])
    r = pos - target
    if np.any(np.sum(r**2, axis=1) < 1e-6):
        return None  # a UAV on the target: the models are singular there
    sensor = np.array([_sensor_code(slot.sensor) for slot in plan.slots], dtype=np.int8)
    hfov, reach = sensor_fov(sensor, s)
    m = len(ids)
    adj = np.zeros((m, m), dtype=bool)
    for i, j in plan.edges:
        adj[i, j] = adj[j, i] = True
    links = plan_sinr(pos, adj, s.comms) if plan.edges else None
    return {
        "logdet_f": _r(formation_logdet(r, sensor, s), 3),
        "gamma": _r(float(gamma(r, hfov, reach, s.coverage)), 4),
        "sinr_min_db": None if links is None else _r(links.min_db, 1),
        "sinr_mean_db": None if links is None else _r(links.mean_db, 1),
    }


def _links(plan: Plan, s: PlanSettings, positions: Mapping[int, Array],
           ) -> tuple[list[list[float | int | None]], dict[int, float]]:
    """Each plan edge between two UAVs with known positions, with the worse direction's
    SINR in dB, and each UAV's minimum SINR over its incoming plan links."""
    ids = [slot.uav_id for slot in plan.slots]
    known = [k for k, u in enumerate(ids) if u is not None and u in positions]
    if len(known) < 2:
        return [], {}
    index = {k: n for n, k in enumerate(known)}
    pos = np.array([positions[ids[k]] for k in known])  # type: ignore[index]
    sinr = link_sinr(received_power(squared_distances(pos), s.comms), s.comms)
    db = 10 * np.log10(np.maximum(sinr, 1e-30))
    out: list[list[float | int | None]] = []
    per: dict[int, float] = {}
    for i, j in plan.edges:
        if i not in index or j not in index:
            continue
        a, b = index[i], index[j]
        worse = float(min(db[a, b], db[b, a]))
        ua, ub = ids[i], ids[j]
        assert ua is not None and ub is not None
        out.append([ua, ub, _r(worse, 1)])
        per[ua] = min(per.get(ua, math.inf), float(db[b, a]))  # what a receives from b
        per[ub] = min(per.get(ub, math.inf), float(db[a, b]))
    return out, per


def _events(events: tuple[Event, ...]) -> list[list[Any]]:
    return [[round(e.t, 2), e.phase.value, e.reason] for e in events]


def build_frame(inp: ConsoleInput, figures: bool = True) -> dict[str, Any]:
    """The frame of ``inp``; ``figures=False`` leaves the achieved figures out (None), for
    a caller that evaluates them at a lower rate than it sends frames."""
    plan = inp.plan
    s = inp.plan_settings
    ids = sorted(inp.uavs)
    positions: dict[int, Array] = {
        u: np.asarray(r.state.position) for u, r in inp.uavs.items() if r.state is not None
    }
    tgt = None if inp.target is None else inp.target.position
    slots = {} if plan is None else {sl.uav_id: sl for sl in plan.slots if sl.uav_id is not None}
    links, per_sinr = ([], {}) if plan is None else _links(plan, s, positions)
    # the numbers of all UAVs at once: one rounding, one tolist (a frame at 48 UAVs ~1 ms)
    known = [u for u in ids if u in positions]
    pos_r = dict(zip(known, np.round(np.array([positions[u] for u in known]), 2).tolist()
                     if known else [], strict=True))
    slotted = [u for u in ids if u in slots and tgt is not None]
    slot_abs = {u: tgt + np.asarray(slots[u].offset) for u in slotted if tgt is not None}
    slot_r = dict(zip(slotted, np.round(np.array([slot_abs[u] for u in slotted]), 2).tolist()
                      if slotted else [], strict=True))
    err = {u: round(float(np.linalg.norm(positions[u] - slot_abs[u])), 2)
           for u in slotted if u in positions}
    uavs = []
    for uid in ids:
        rec = inp.uavs[uid]
        st, status = rec.state, rec.status
        slot = slots.get(uid)
        uavs.append({
            "id": uid,
            "sensor": None if rec.sensor is None else rec.sensor.value,
            "p": pos_r.get(uid),
            "yaw": None if st is None else round(st.yaw, 3),
            "online": bool(inp.online.get(uid, False)),
            "lifecycle": None if status is None else status.lifecycle.value,
            "mode": None if status is None else status.mode,
            "armed": None if status is None else status.armed,
            "link_age": None if status is None or status.link_age_s is None
            else round(status.link_age_s, 2),
            "loop": None if (hz := rec.loop_rate(inp.now)) is None else round(hz, 1),
            "failsafe": None if status is None else status.failsafe.value,
            "slot": None if slot is None else slot.index,
            "slot_p": slot_r.get(uid),
            "err": err.get(uid),
            "sinr": _r(per_sinr[uid], 1) if uid in per_sinr else None,
        })
    plan_out = None
    if plan is not None:
        f = plan.figures
        plan_out = {
            "id": plan.plan_id,
            "variant": plan.variant,
            "planned": {"logdet_f": _r(f.logdet_f, 3), "gamma": _r(f.gamma, 4),
                        "sinr_min_db": None if f.sinr_min_db is None else _r(f.sinr_min_db, 1),
                        "sinr_mean_db": None if f.sinr_mean_db is None
                        else _r(f.sinr_mean_db, 1)},
            "achieved": None if tgt is None or not figures
            else achieved_figures(plan, s, tgt, positions),
        }
    target = None
    if inp.target is not None:
        c = inp.target.covariance
        target = {
            "p": _vec(inp.target.position, 3),
            "v": _vec(inp.target.velocity, 3),
            "cov_xy": [[_r(float(c[0, 0]), 6), _r(float(c[0, 1]), 6)],
                       [_r(float(c[1, 0]), 6), _r(float(c[1, 1]), 6)]],
            "sigma_z": _r(math.sqrt(max(0.0, float(c[2, 2]))), 4),
        }
    cam, lid = s.sensors.camera, s.sensors.lidar
    return {
        "v": FRAME_VERSION,
        "mode": inp.mode,
        "mission": inp.mission,
        "t": round(inp.now, 3),
        "t0": round(inp.started, 3),
        "phase": inp.phase,
        "origin": None if inp.origin is None else inp.origin.model_dump(mode="json"),
        "target": target,
        "truth": None if inp.truth is None else _vec(inp.truth),
        "uavs": uavs,
        "links": links,
        "sinr_floor_db": s.comms.sinr_min_db,
        "loop_told_hz": SLOW_LOOP_HZ,  # a loop slower is shown as such
        "fov": {"camera": [cam.hfov_deg, cam.range_max_m],
                "lidar": [lid.hfov_deg, lid.range_max_m]},
        "plan": plan_out,
        "events": _events(inp.events),
        "notices": _events(inp.notices[-NOTICES_SHOWN:]),
    }
