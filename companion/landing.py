"""A companion's column and its way home: whether it may land straight down or climb
straight up into the autopilot's return, where it goes to do so instead when it may not and
no ground service will move it, and the flight home that a return is (no I/O, no clock).

The daemon asks :meth:`LandingColumn.blocked_by` before every land (a command, an abort, a
failsafe) and every return: a UAV heard below this one, too close across, makes a land hold
instead (:func:`companion.control.column.landing_blockers`). With the ground there, the
ground moves a held UAV in the mission's landing (``gcs.landing.clear_places``). Without
it, a UAV holding over another would hover until its battery ran low and its autopilot
landed it there all the same, so :meth:`LandingColumn.relocation` gives it a column of its
own (:func:`companion.control.column.clear_column`) as a one-slot anchored plan
(:func:`infoswarm.columns.relocation_plan`) for the formation law to fly; the daemon lands
it once :meth:`LandingColumn.arrived`, the column checked again.

A return flies home by the formation law (:meth:`LandingColumn.home_flight`, the setting
``return_flight = "formation"``): a one-slot anchored plan to ``return_altitude_m`` over
the UAV's launch point (where it last stood on the ground, :meth:`LandingColumn.on_ground`),
flown with the separation keeping of every flight, then a land there, checked as any land;
held there (a UAV landed within ``land_column_m`` of the launch point), it lands from a
clear column near it, the ground there or not: the flight home is the UAV's own way.
An autopilot's RTL would climb every UAV to one altitude and fly it straight home: the
swarm's paths converge on the homes (the 24-UAV operator's return passed pairs 0.5 m apart;
docs/mission.md). Where that is not possible (no launch point known, no slot to fly it
with) or not wanted (``return_flight = "autopilot"``) the return is the autopilot's RTL,
which climbs straight up first: for it :meth:`LandingColumn.blocked_by` names every UAV
heard above it in its column (of a stacked pair the upper one goes, the lower one holds),
and the ground-lost failsafe's RTL moves to a clear column as its land does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from companion.control.column import clear_column, landing_blockers, return_blockers
from companion.control.types import HeardState, Vec3
from companion.link.base import FlightMode
from companion.settings import FailsafeSettings, ReturnFlight
from infoswarm.columns import relocation_plan
from infoswarm.domain.plan import Plan
from protocol.messages import LAND_COLUMN_BLOCKED, RETURN_COLUMN_BLOCKED

ARRIVED_M = 0.5
"""At the clear column (or home) within this across: the spec's formation tolerance."""

ARRIVED_SPEED_M_S = 0.5
"""... and slower than this: settled there, not passing through (chosen: a UAV that passed
over its home at 4.8 m/s and was told to land there braked 3.4 m beyond it, into the next
home's way, in the 24-UAV operator's return; at 0.5 m/s an autopilot's land stops within
centimetres)."""


def _settled(at: Vec3, velocity: Vec3, place: Vec3) -> bool:
    return (math.hypot(at[0] - place[0], at[1] - place[1]) <= ARRIVED_M
            and math.hypot(*velocity) < ARRIVED_SPEED_M_S)


class LandingColumn:
    """One UAV's column checks, its own relocations and its way home (the state between
    ticks)."""

    def __init__(self, uav_id: int, settings: FailsafeSettings, a_brake: float) -> None:
        self.uav_id = uav_id
        self.settings = settings
        self.a_brake = a_brake
        self.held = False  # a land or return was held, and the column is not yet clear
        self.place: Vec3 | None = None  # the clear column being flown to
        self.then = FlightMode.LAND  # what it does there: land, or return
        self.relocations = 0  # how many times it has flown to one
        self.launch: Vec3 | None = None  # where it last stood on the ground (ENU)
        self.homing = False  # the place flown to is home (its return)
        self.homed = False  # flown home since it took off: what is left of a return is a land

    def on_ground(self, position: Vec3) -> None:
        """The UAV stands here on the ground (ready, armed, landed): its launch point."""
        self.launch, self.homed = position, False

    def drop(self) -> None:
        """A plan from the ground supersedes the UAV's own way (to a column, or home)."""
        self.place, self.homing = None, False

    @property
    def return_mode(self) -> FlightMode:
        """What a return asks of the autopilot where it cannot fly home by the formation
        law: once home, the land that is left; else its RTL."""
        return FlightMode.LAND if self.homed else FlightMode.RETURN

    def home_flight(self, plan: Plan | None, position: Vec3, velocity: Vec3) -> Plan | None:
        """The plan that flies this UAV (at ``position``) home by the formation law, to
        ``return_altitude_m`` over its launch point, to land there (its id ends
        ``-home-<uav>``); None when the return is the autopilot's (``return_flight``), the
        launch point is not known (a companion started in flight), this UAV has no slot in
        ``plan`` (its sensor is not known), or it has flown home already (or is settled over
        its launch point: :attr:`return_mode` is then the land)."""
        f = self.settings
        if (f.return_flight is not ReturnFlight.FORMATION or self.launch is None
                or self.homed or plan is None or plan.slot_of_uav(self.uav_id) is None):
            return None
        x, y, z = self.launch
        if _settled(position, velocity, self.launch):
            self.homed = True
            return None
        self.place, self.then, self.homing = (x, y, z + f.return_altitude_m), FlightMode.LAND, True
        return relocation_plan(plan, {self.uav_id: self.place}, f"home-{self.uav_id}")

    def blocked_by(self, mode: FlightMode, position: Vec3 | None,
                   heard: Mapping[int, HeardState], now: float) -> str:
        """Who is in this UAV's way for ``mode``, for the refusal: below it for a land,
        above it for a return's climb ('' if nobody it knows of, or without its own
        position: then it goes as asked)."""
        if position is None:
            return ""
        f = self.settings
        words, find = ((LAND_COLUMN_BLOCKED, landing_blockers) if mode is FlightMode.LAND
                       else (RETURN_COLUMN_BLOCKED, return_blockers))
        found = find(self.uav_id, position, heard, now, f.land_column_m, f.neighbour_stale_s,
                     f.autopilot_offboard_timeout_s, self.a_brake)
        return "" if not found else f"{words} by " + ", ".join(b.describe() for b in found[:3])

    def relocation(self, plan: Plan | None, position: Vec3, heard: Mapping[int, HeardState],
                   now: float, then: FlightMode = FlightMode.LAND) -> Plan | None:
        """The plan that flies this held UAV to the nearest clear column, to ``then`` (land
        or return) from there (its id ends ``-own-<uav>``), or None: no attempt left
        (``column_relocations``), no slot in ``plan`` (its sensor is not known), or no
        clear column within the rings (it holds)."""
        f = self.settings
        if (plan is None or self.relocations >= f.column_relocations
                or plan.slot_of_uav(self.uav_id) is None):
            return None
        place = clear_column(self.uav_id, position, heard, now, f.column_clearance_m,
                             f.neighbour_stale_s, f.autopilot_offboard_timeout_s, self.a_brake)
        if place is None:
            return None
        self.relocations += 1
        self.place, self.then, self.homing = place, then, False
        return relocation_plan(plan, {self.uav_id: place}, f"own-{self.uav_id}")

    def arrived(self, position: Vec3, velocity: Vec3) -> bool:
        """At the column flown to, or home, (and no longer flying to it): within
        ``ARRIVED_M`` across, slower than ``ARRIVED_SPEED_M_S`` (it lands from whatever
        height it is at)."""
        place = self.place
        if place is None or not _settled(position, velocity, place):
            return False
        self.homed = self.homed or self.homing
        self.place, self.homing = None, False
        return True

