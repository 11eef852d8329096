"""The per-UAV daemon: the distributed controller (pure math) and its MAVLink link."""
