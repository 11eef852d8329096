"""Several whole companions in one process, for simulation (issue 11: 48 UAVs on one
2-core machine).

Each companion is exactly the daemon a UAV runs (:class:`companion.daemon.Companion`), with
its own MAVLink link to its own (mock) vehicle, its own Zenoh session and its own command
worker; they share the interpreter and a few loop threads that tick them
(:mod:`companion.loop`, the loop an aircraft's daemon runs for its one companion), by
default one for all: a loop waits on its companions' links at once, and runs the ticks of
those whose positions came, one after another. Secured (``infoswarm companions --fleet``),
each has its own identity as well: its session opens with ``uav-<id>``'s certificate, so
the router's access-control list, which matches the certificate's common name, lets it
speak only as its own UAV (one companion of a host is no more able to put on another's keys
than a companion on another aircraft), and it signs MAVLink with its own UAV's key. Nothing
here is for an aircraft, which runs one ``infoswarm companion`` per UAV: on one machine,
one process per companion pays a Python interpreter, its import and its threads per UAV:
measured, a companion costs about 7 % of a core alone and 3.2-3.6 % in a host of 12
(docs/scale.md).

One companion that fails to start is reported and left out; the others fly on. A tick
that fails is counted and logged by its own companion and does not stop the others.
"""

from __future__ import annotations

import logging
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass

from companion.daemon import Companion
from companion.link.mavlink import MavlinkLink
from companion.loop import run_companions
from companion.sensing.wiring import open_detections
from companion.settings import CompanionSettings
from companion.wire import MissionWire
from infoswarm.startup import freeze_startup_objects
from protocol.keys import MissionKeys, uav_sender
from protocol.transport import Transport

log = logging.getLogger(__name__)

SWITCH_INTERVAL_S = 0.001
"""The interpreter's thread switch interval in a host of several loops (CPython's default
is 5 ms): a loop back from a socket call waits at most this long for the interpreter while
another loop's Python runs."""


def open_companion(settings: CompanionSettings) -> tuple[Companion, Transport]:
    """One whole companion, as ``infoswarm companion`` opens it: its Zenoh session, its
    wire, its local detector's seam (when enabled), its MAVLink link (connected), the
    daemon. The caller runs ``companion.run(stop)`` and closes the transport after it."""
    keys = MissionKeys(settings.mission, settings.key_root)
    transport = Transport.open(
        settings.zenoh, keys, uav_sender(settings.uav_id), receive=settings.receive
    )
    try:
        wire = MissionWire(transport, settings.uav_id, settings.rates.beacon_hz)
        link = MavlinkLink(settings.mavlink, telemetry_hz=settings.control.rate_hz)
        detections = None
        try:
            if settings.detections.enabled:
                detections = open_detections(settings, transport)
            link.connect(receive_thread=False)  # the loop reads (companion.loop)
        except Exception:
            if detections is not None:
                detections.close()
            wire.close()
            raise
        return Companion(settings, link, wire, detections=detections), transport
    except Exception:
        transport.close()
        raise


@dataclass
class Hosted:
    uav_id: int
    companion: Companion
    transport: Transport


class FleetHost:
    """Companions of ``settings`` (one per UAV), ticked by loop threads of ``per_loop``
    companions each (None: one loop for all), in this process
    (:func:`companion.loop.run_companions`).

    One loop for all is the default, measured: a loop's ticks run one after another, so the
    last of 12 sends its setpoint about 12 ticks' time after its position (17 ms at 24 UAVs on
    this 2-core machine, against 2-4 ms for a thread per companion), but several loops are no
    faster, since every tick's Python waits for the one interpreter anyway, and they cost the
    switches between them: at 24 UAVs (2 hosts), one loop each 19 % of the intervals late,
    3.5 % of a core per companion; 3 loops of 4 each 24 % (docs/companion.md, "A fleet
    host's loop")."""

    def __init__(self, settings: Sequence[CompanionSettings], per_loop: int | None = None) -> None:
        if per_loop is not None and per_loop < 1:
            raise ValueError(f"companions per loop must be at least 1, not {per_loop}")
        ids = [s.uav_id for s in settings]
        if len(set(ids)) != len(ids):
            raise ValueError(f"UAV ids must differ within a host: {ids}")
        for what, files in (
            ("Zenoh identity", [s.zenoh.config_file for s in settings]),
            ("MAVLink signing key", [s.mavlink.signing_key_file for s in settings]),
        ):
            given = [f for f in files if f is not None]
            if len(set(given)) != len(given):
                raise ValueError(f"each companion of a host needs its own {what}: {files}")
        self.settings = list(settings)
        self.per_loop = per_loop
        self.hosted: list[Hosted] = []
        self.failed: dict[int, str] = {}
        self.threads: list[threading.Thread] = []
        self.errors: list[BaseException] = []

    def start(self, stop: threading.Event) -> None:
        """Open every companion and start the loops (a failing one is logged and skipped)."""
        for s in self.settings:
            try:
                companion, transport = open_companion(s)
            except Exception as exc:  # one UAV's trouble is not the others'
                log.exception("companion of UAV %d did not start", s.uav_id)
                self.failed[s.uav_id] = f"{type(exc).__name__}: {exc}"
                continue
            self.hosted.append(Hosted(s.uav_id, companion, transport))
        per_loop = self.per_loop or max(1, len(self.hosted))
        loops = max(1, -(-len(self.hosted) // per_loop))
        if loops > 1:
            sys.setswitchinterval(SWITCH_INTERVAL_S)
        freeze_startup_objects()
        for k in range(loops):  # even loops: 12 by 4 is 3 x 4, 10 by 4 is 4 + 3 + 3
            group = self.hosted[k::loops]
            self.threads.append(threading.Thread(
                target=self._run, args=(group, stop), daemon=True,
                name=f"companions {', '.join(str(h.uav_id) for h in group)}"))
        for thread in self.threads:
            thread.start()

    def _run(self, group: list[Hosted], stop: threading.Event) -> None:
        try:  # returns after every companion's shutdown (hold, close wire and link)
            run_companions([h.companion for h in group], stop)
        except BaseException as exc:
            self.errors.append(exc)
            log.exception("a loop of companions ended")
        finally:
            for h in group:
                h.transport.close()

    def join(self, timeout_s: float | None = None) -> None:
        for thread in self.threads:
            thread.join(timeout_s)

    def run(self, stop: threading.Event) -> int:
        """Start, wait for ``stop``, let every companion shut down; 0 if all flew."""
        self.start(stop)
        stop.wait()
        self.join(timeout_s=15.0)
        return 1 if self.failed or self.errors else 0
