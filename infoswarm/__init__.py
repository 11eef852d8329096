"""infoswarm: information-optimal cooperative perception for UAV swarms.

The distribution holds five packages:

- ``gcs``        the ground service: planning (pure math), slot assignment, mission.
- ``companion``  the per-UAV daemon: distributed controller (pure math) and MAVLink link.
- ``protocol``   what crosses the wire: key expressions, message schemas, encoding.
- ``sim_bridge`` the simulated aircraft: the mock MAVLink vehicle and the swarm simulator.
- ``infoswarm``  this package: the command line, the exception root, settings loading.
"""

__version__ = "0.1.0"
