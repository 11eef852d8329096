"""MAVLink 2 signing on the companion's pymavlink link, the signature checked first.

:class:`LinkSigning` is installed on a pymavlink ``MAVLink`` object (``conn.mav``):

- outgoing: pymavlink signs every frame (``sign_outgoing``) with our key and link id; the
  timestamp is moved up to the wall clock and to the newest timestamp heard in a verified
  frame (MAVLink signing spec) by :meth:`LinkSigning.tick`, which the link calls under its
  send lock once a heartbeat period, so an autopilot that rebooted, or whose clock runs
  ahead, accepts the stream as new.
- incoming: pymavlink's own ``check_signature`` (2.4.50) stores a frame's timestamp
  *before* it compares the signature, so one forged frame dated in the future locks the
  real autopilot out for good. This replaces it on the instance with
  :class:`infoswarm.mavlink_signing.Verifier` (the mock vehicles' verifier: one
  implementation), which moves a stream's timestamp only on a frame whose signature
  verified. Unsigned frames are refused (``allow_unsigned_callback``). Every refusal is
  counted by kind in :attr:`LinkSigning.refused` and pymavlink turns the frame into
  ``BAD_DATA``, which the link drops: nothing of it is believed.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from infoswarm.fleetkeys import read_mavlink_key
from infoswarm.mavlink_signing import Check, Verifier, signing_timestamp

log = logging.getLogger(__name__)


class LinkSigning:
    """One key, for one pymavlink connection at a time (re-installed on a reopen)."""

    def __init__(self, key: bytes, link_id: int = 0,
                 wall_clock: Callable[[], float] = time.time) -> None:
        self._verifier = Verifier(key)  # checks the key's length
        self._key = key
        self.link_id = link_id
        self._wall = wall_clock
        self._lock = threading.Lock()
        self.refused: Counter[Check] = Counter()
        self.accepted = 0
        self._just_failed = False
        self._heard = 0  # the newest timestamp of a verified frame

    @classmethod
    def from_file(cls, path: Path, link_id: int = 0) -> LinkSigning:
        return cls(read_mavlink_key(path), link_id)

    def install(self, mav: Any) -> None:
        """Sign what ``mav`` sends; check what it receives (signature first)."""
        signing = mav.signing
        signing.secret_key = self._key
        signing.link_id = self.link_id
        signing.sign_outgoing = True
        signing.timestamp = max(int(signing.timestamp), self.now())
        signing.allow_unsigned_callback = self._unsigned
        mav.check_signature = lambda msgbuf, src_system, src_component: self._check(
            bytes(msgbuf))

    def now(self) -> int:
        return signing_timestamp(self._wall())

    def tick(self, mav: Any) -> None:
        """Move the outgoing timestamp up to the wall clock and to the newest verified
        timestamp heard (MAVLink signing: an autopilot whose clock runs ahead of ours still
        takes our stream as new). Call under the link's send lock: pymavlink's signing
        reads and increments it there."""
        with self._lock:
            target = max(self.now(), self._heard)
        mav.signing.timestamp = max(int(mav.signing.timestamp), target)

    def _check(self, raw: bytes) -> bool:
        with self._lock:
            result = self._verifier.check(raw, self.now())
            if result is Check.OK:
                self.accepted += 1
                self._heard = max(self._heard, int.from_bytes(raw[-12:-6], "little"))
                return True
            self._refuse(result)
            self._just_failed = True
        return False

    def _unsigned(self, mav: Any, msg_id: int) -> bool:
        # pymavlink asks here for an unsigned frame, and again after a failed signature
        # (already counted): never accept, count only the unsigned ones
        with self._lock:
            if self._just_failed:
                self._just_failed = False
            else:
                self._refuse(Check.UNSIGNED)
        return False

    def _refuse(self, result: Check) -> None:
        self.refused[result] += 1
        if sum(self.refused.values()) == 1:
            log.warning("MAVLink: refused a frame from the vehicle (%s); further refusals "
                        "are counted", result.value)

    def refusals(self) -> dict[str, int]:
        with self._lock:
            return {c.value: n for c, n in self.refused.items()}


def signing_counters(link: object) -> dict[str, int]:
    """A link's signing refusals as status counters (``mavlink_refused.<kind>``), non-zero
    only; nothing for a link without signing."""
    signing = getattr(link, "signing", None)
    if not isinstance(signing, LinkSigning):
        return {}
    with signing._lock:
        return {f"mavlink_refused.{check.name.lower()}": n
                for check, n in signing.refused.items() if n}
