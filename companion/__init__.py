"""The per-UAV daemon: plan, target and neighbours in over Zenoh, velocity setpoints out over
MAVLink, with its lifecycle and failsafes (``infoswarm companion``; docs/companion.md).

``control`` holds the formation controller (pure math); ``link`` the vehicle-link interface
and its pymavlink backend; ``daemon`` the loop that joins them.
"""
