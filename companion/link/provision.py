"""Give an autopilot its MAVLink 2 signing key: SETUP_SIGNING, then proof it took.

``infoswarm keys provision --fleet DIR --uav N --mavlink URL`` runs :func:`provision`:

1. open the link (over USB: PX4 1.17 takes SETUP_SIGNING nowhere else, and the message
   carries the key in clear), wait for the autopilot's heartbeat; if it already has a key
   (``current_key``), every frame both ways is signed and checked with that one;
2. send SETUP_SIGNING (the new key, our signing timestamp as the initial one) to the
   autopilot (disarmed: PX4, ArduPilot and the mock refuse it while armed);
3. switch this end to the new key and wait for a heartbeat that verifies with it.

Only step 3 says the key is in place: an autopilot that ignores the message (armed, not
USB, no signing support) goes on sending frames the new key does not verify.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

from companion.link.signing import LinkSigning
from infoswarm.mavlink_signing import signing_timestamp

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink: it reads this on import
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav


@dataclass(frozen=True)
class Provisioned:
    ok: bool
    detail: str
    system_id: int | None = None


def _heartbeat(conn: Any, timeout_s: float) -> Any:
    """The autopilot's next HEARTBEAT (None if none in ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="HEARTBEAT", blocking=True,
                              timeout=max(0.05, deadline - time.monotonic()))
        if msg is not None and msg.get_srcComponent() == mav.MAV_COMP_ID_AUTOPILOT1:
            return msg
    return None


def provision(
    url: str,
    key: bytes,
    *,
    current_key: bytes | None = None,
    timeout_s: float = 5.0,
    source_system: int = 255,
    source_component: int = 191,
) -> Provisioned:
    LinkSigning(key)  # checks the key's length before anything is sent
    conn = mavutil.mavlink_connection(url, source_system=source_system,
                                      source_component=source_component, dialect="common")
    try:
        if current_key is not None:
            LinkSigning(current_key).install(conn.mav)
        hb = _heartbeat(conn, timeout_s)
        if hb is None:
            return Provisioned(False, f"no autopilot heartbeat on {url} in {timeout_s} s"
                               + (" (with the current key)" if current_key else ""))
        system = int(hb.get_srcSystem())
        conn.mav.setup_signing_send(system, mav.MAV_COMP_ID_AUTOPILOT1, list(key),
                                    signing_timestamp(time.time()))
        new = LinkSigning(key)
        new.install(conn.mav)
        if _heartbeat(conn, timeout_s) is None or new.accepted == 0:
            return Provisioned(False, "the autopilot did not take the key (armed? not USB? "
                               f"no signing support?): {new.refusals() or 'nothing heard'}",
                               system)
        return Provisioned(True, f"system {system} signs with the new key", system)
    finally:
        conn.close()
