"""The companion's errors, under the project's root (``infoswarm.errors``).

::

    InfoswarmError
     +-- LinkError                  (infoswarm.errors) a vehicle link failed
     |    +-- LinkClosedError       the link was closed; it cannot be reopened
     |    +-- LinkTimeoutError      no heartbeat, or no COMMAND_ACK, within the deadline
     +-- CompanionError             the companion refuses or cannot do something
          +-- LifecycleError        a lifecycle transition the table does not allow

pymavlink's exceptions (OSError from its sockets) are translated in ``companion.link``.
"""

from __future__ import annotations

from infoswarm.errors import InfoswarmError, LinkError


class LinkClosedError(LinkError):
    """The link was closed; a closed link is not reopened (make a new one)."""


class LinkTimeoutError(LinkError):
    """Nothing arrived within the deadline (a heartbeat, a COMMAND_ACK)."""

    def __init__(self, what: str, timeout_s: float) -> None:
        self.what = what
        self.timeout_s = timeout_s
        super().__init__(f"no {what} within {timeout_s:.3g} s")


class CompanionError(InfoswarmError):
    """The companion refuses or cannot do something."""


class LifecycleError(CompanionError):
    """A transition that the lifecycle's table does not allow."""

    def __init__(self, current: str, wanted: str, reason: str) -> None:
        self.current = current
        self.wanted = wanted
        self.reason = reason
        super().__init__(f"lifecycle: {current} -> {wanted} is not allowed ({reason})")
