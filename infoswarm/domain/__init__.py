"""The domain types: what the math computes and the wire carries, owned by neither.

- :mod:`infoswarm.domain.plan`: the formation (slots, graph, leader, figures).
- :mod:`infoswarm.domain.detection`: one sensor's measurement of the target, with its pose.
- :mod:`infoswarm.domain.estimate`: the tracker's target state and covariance.

The planner, the controller and the tracker import these; so do the message schemas of
:mod:`protocol`. Nothing here does I/O or imports Zenoh, MAVLink or a clock.
"""
