"""The simulated aircraft: the mock MAVLink vehicle and the offline swarm simulator."""
