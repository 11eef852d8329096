"""The offline swarm simulator: the paper's scenario, the batched controller, the metrics."""

from sim_bridge.simulator.metrics import FlightMetrics, flight_metrics, min_separation
from sim_bridge.simulator.scenario import ScenarioSettings, VehicleModel
from sim_bridge.simulator.swarm import SimResult, simulate

__all__ = [
    "FlightMetrics",
    "ScenarioSettings",
    "SimResult",
    "VehicleModel",
    "flight_metrics",
    "min_separation",
    "simulate",
]
