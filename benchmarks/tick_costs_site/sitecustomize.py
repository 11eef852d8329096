"""Loaded by every child process of ``benchmarks/tick_costs.py`` (its folder is put first on
``PYTHONPATH``): with ``TICK_COSTS_OUT`` set, it wraps the companion's steps listed below
with ``time.thread_time`` and writes, every 2 s and at exit, ``<pid>.json`` there: per step,
[calls, CPU seconds]. Processes without the companion's modules wrap nothing but import
them (harmless: the ground's and the mock's figures then include that). Not for flight."""

from __future__ import annotations

import os

if os.environ.get("TICK_COSTS_OUT"):
    import atexit
    import functools
    import importlib
    import json
    import threading
    import time
    from collections.abc import Callable
    from typing import Any

    STEPS: list[tuple[str, str | None, list[str]]] = [
        ("companion.daemon", "Companion", ["step", "_take_inputs", "_setpoint", "_stream",
                                           "_publish_state", "_publish_status",
                                           "_watch_failsafes", "_follow_link",
                                           "_follow_vehicle"]),
        ("companion.loop", None, ["_read"]),
        ("companion.neighbours", "NeighbourFeed", ["states"]),
        ("companion.wire", "NewestOf", ["get"]),
        ("companion.sensing.publisher", "DetectionPublisher", ["on_tick", "_judge", "_send"]),
        ("companion.sensing.source", "UdpDetectionSource", ["poll"]),
        ("companion.link.mavlink", "MavlinkLink", ["read", "_handle", "send_velocity_ned",
                                                   "telemetry"]),
        ("protocol.transport", "Publisher", ["put"]),
        ("protocol.transport", "DrainedSubscription", ["take"]),
        ("protocol.receive", "ReceiveRules", ["accept_many", "_judge"]),
        # pymavlink's parts of a read: the datagram's recvfrom (the last, empty one of each
        # read included) and a frame's decode
        ("pymavlink.mavutil", "mavudp", ["recv"]),
        ("pymavlink.dialects.v20.common", "MAVLink", ["decode"]),
    ]
    NAMES = {  # functions imported by name into these modules, wrapped there
        "companion.daemon": ["own_state", "guard_setpoint"],
        "companion.setpoint": ["formation_neighbours", "neighbour_kinematics", "control_step"],
    }
    _costs: dict[str, list[float]] = {}

    def _wrap(name: str, f: Callable[..., Any]) -> Callable[..., Any]:
        cost = _costs.setdefault(name, [0, 0.0])
        clock = time.thread_time

        @functools.wraps(f)
        def timed(*args: Any, **kwargs: Any) -> Any:
            t = clock()
            try:
                return f(*args, **kwargs)
            finally:
                cost[0] += 1
                cost[1] += clock() - t
        return timed

    def _install() -> None:
        for module, owner_name, names in STEPS:
            m = importlib.import_module(module)
            owner = getattr(m, owner_name) if owner_name else m
            for n in names:
                setattr(owner, n, _wrap(f"{owner_name or module}.{n}", getattr(owner, n)))
        for module, names in NAMES.items():
            m = importlib.import_module(module)
            for n in names:
                setattr(m, n, _wrap(n, getattr(m, n)))

    def _dump() -> None:
        path = os.path.join(os.environ["TICK_COSTS_OUT"], f"{os.getpid()}.json")
        with open(path, "w") as fh:
            json.dump(_costs, fh)

    def _every_2_s() -> None:
        while True:
            time.sleep(2.0)
            _dump()

    _install()
    threading.Thread(target=_every_2_s, name="tick-costs", daemon=True).start()
    atexit.register(_dump)
