"""The mock vehicle: a MAVLink 2 multicopter over UDP that behaves as PX4 (or ArduPilot
Copter) does, so that MAVSDK, pymavlink and the companion can fly it with no SITL binary.

Layout (each module small, pure unless it says otherwise):

- ``modes``      PX4 custom main/sub modes, ArduPilot Copter modes, the per-flavour rules
- ``settings``   the pydantic settings (PX4 parameter defaults, with their names)
- ``vehicle``    the vehicle: flight modes, timeouts and physics; ``step(dt)``, no I/O
- ``environment`` wind gusts, GPS error and battery drain (seeded)
- ``messages``   framing, decoding and the telemetry builders (pure, tested from bytes)
- ``signing``    MAVLink 2 signing, verified in the safe order
- ``commands``   what each received message does to the vehicle, and the replies
- ``params``     the parameter protocol over a few flight settings
- ``telemetry``  the stream schedule (SET_MESSAGE_INTERVAL)
- ``faults``     loss, delay, cuts and corrupted bytes on a link
- ``endpoint``   the UDP socket of one vehicle (I/O)
- ``fleet``      many vehicles, one loop, a background thread and the test harness (I/O)
"""

from sim_bridge.mock.errors import FleetCrashed, FleetStateError, MockError
from sim_bridge.mock.fleet import LinkControl, MockFleet, VehicleTruth, free_port_block
from sim_bridge.mock.modes import Flavour, Mode
from sim_bridge.mock.settings import Home, LossAction, MockSettings
from sim_bridge.mock.vehicle import LandedState, Setpoint, Vehicle

__all__ = [
    "Flavour",
    "FleetCrashed",
    "FleetStateError",
    "Home",
    "LandedState",
    "LinkControl",
    "LossAction",
    "MockError",
    "MockFleet",
    "MockSettings",
    "Mode",
    "Setpoint",
    "Vehicle",
    "VehicleTruth",
    "free_port_block",
]
