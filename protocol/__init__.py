"""What crosses the wire between the ground service and the companions.

- :mod:`protocol.keys`: the key expressions under ``swarm/<mission>``, ids and senders.
- :mod:`protocol.messages`: the envelope and the message bodies (pydantic v2, units and
  ranges in their fields); :mod:`infoswarm.domain.plan` is the plan the planner writes and the
  companions fly.
- :mod:`protocol.encoding`: the one encoding (JSON through pydantic-core).
- :mod:`protocol.receive`: the rules every received message must pass (pure).
- :mod:`protocol.channels`: thread-safe hand-over from Zenoh's threads.
- :mod:`protocol.transport`: the thin layer over zenoh-python (the only importer of
  ``zenoh``); :mod:`protocol.router_cli`: ``infoswarm router``.
- :mod:`protocol.testing`: loopback sessions, free ports and deadlines for tests.

Importing this package imports none of them (``infoswarm --help`` stays fast).
"""
