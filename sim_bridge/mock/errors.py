"""The mock vehicle's exceptions.

::

    InfoswarmError
     +-- MockError            the mock fleet cannot do what was asked
          +-- FleetStateError a lifecycle call out of order (start twice, use after close)
          +-- FleetCrashed    the fleet's loop died; ``__cause__`` is why
"""

from __future__ import annotations

from infoswarm.errors import InfoswarmError


class MockError(InfoswarmError):
    """The mock fleet cannot do what was asked."""


class FleetStateError(MockError):
    """A lifecycle call out of order: starting twice, using a closed fleet."""


class FleetCrashed(MockError):
    """The fleet's loop raised; the original exception is the ``__cause__``."""
