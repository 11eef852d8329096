"""A companion's own landing column (companion.landing): the refusal's words, the plan that
moves a held UAV when no ground service will, its bound, and the arrival."""

from __future__ import annotations

import math

from companion.landing import ARRIVED_M, ARRIVED_SPEED_M_S, LandingColumn
from companion.link.base import FlightMode
from companion.settings import FailsafeSettings
from companion.testing import make_plan
from protocol.messages import LAND_COLUMN_BLOCKED, RETURN_COLUMN_BLOCKED, UavState

NOW = 1000.0
STILL = (0.0, 0.0, 0.0)
BELOW = {13: UavState(uav_id=13, position=(0.1, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), yaw=0.0,
                      stamp=NOW)}


def column(**failsafe: float) -> LandingColumn:
    return LandingColumn(22, FailsafeSettings(**failsafe), a_brake=3.0)


def test_the_refusal_names_the_uav_below_and_a_clear_column_says_nothing() -> None:
    c = column()
    said = c.blocked_by(FlightMode.LAND, (0.0, 0.0, 2.0), BELOW, NOW)
    assert said.startswith(LAND_COLUMN_BLOCKED) and "UAV 13 0.1 m across and 2.0 m below" in said
    assert c.blocked_by(FlightMode.LAND, (3.0, 0.0, 2.0), BELOW, NOW) == ""
    assert c.blocked_by(FlightMode.LAND, None, BELOW, NOW) == ""  # no position: as asked
    # a return meets the UAV above, not UAV 13 below
    assert c.blocked_by(FlightMode.RETURN, (0.0, 0.0, 2.0), BELOW, NOW) == ""
    above = {**BELOW, 9: UavState(uav_id=9, position=(0.0, 0.3, 5.0), velocity=(0.0, 0.0, 0.0),
                                  yaw=0.0, stamp=NOW)}
    said = c.blocked_by(FlightMode.RETURN, (0.0, 0.0, 2.0), above, NOW)
    assert said == f"{RETURN_COLUMN_BLOCKED} by UAV 9 0.3 m across and 3.0 m above"
    assert c.blocked_by(FlightMode.RETURN, (6.0, 0.0, 2.0), above, NOW) == ""


def test_a_held_uav_gets_a_one_slot_plan_to_a_clear_column_a_bounded_number_of_times() -> None:
    flown = make_plan([(0.0, 0.0, 2.0), (0.0, 5.0, 0.0)], [22, 13])
    c = column(column_relocations=2, column_clearance_m=4.0)
    for attempt in (1, 2):
        plan = c.relocation(flown, (0.0, 0.0, 2.0), BELOW, NOW)
        assert plan is not None and plan.anchored and len(plan.slots) == 1
        assert plan.plan_id == "p1-own-22"  # not the ground's "-relocate"
        slot = plan.slots[0]
        assert slot.uav_id == 22 and slot.sensor is flown.slots[0].sensor
        assert c.place is not None and slot.offset == c.place
        assert math.hypot(c.place[0] - 0.1, c.place[1]) >= 4.0 and c.place[2] == 2.0
        assert c.relocations == attempt
    assert c.then is FlightMode.LAND
    assert c.relocation(flown, (0.0, 0.0, 2.0), BELOW, NOW) is None  # the bound
    back = column()
    assert back.relocation(flown, (0.0, 0.0, 2.0), BELOW, NOW, FlightMode.RETURN) is not None
    assert back.then is FlightMode.RETURN
    no_slot = make_plan([(0.0, 0.0, 2.0)], [5])
    assert column().relocation(no_slot, (0.0, 0.0, 2.0), BELOW, NOW) is None
    assert column().relocation(None, (0.0, 0.0, 2.0), BELOW, NOW) is None


def test_arrival_is_within_the_tolerance_across_settled_and_ends_the_move() -> None:
    c = column()
    assert not c.arrived((0.0, 0.0, 2.0), STILL)  # going nowhere
    c.place = (4.0, 0.0, 2.0)
    assert not c.arrived((4.0 - 1.1 * ARRIVED_M, 0.0, 2.0), STILL)
    # passing over it is not there: told to land, it would brake beyond it
    assert not c.arrived((4.0, 0.0, 2.0), (1.1 * ARRIVED_SPEED_M_S, 0.0, 0.0))
    assert not c.arrived((4.0, 0.0, 2.0), (0.0, 0.0, -1.1 * ARRIVED_SPEED_M_S))
    assert c.arrived((4.0 - 0.9 * ARRIVED_M, 0.0, 7.0), (0.3, 0.0, 0.2))  # across only
    assert c.place is None and not c.arrived((4.0, 0.0, 2.0), STILL)


def test_a_return_flies_home_over_the_launch_point_once_then_is_the_land() -> None:
    """The return's own flight (``return_flight = "formation"``): a one-slot plan to
    ``return_altitude_m`` over where the UAV last stood on the ground; flown once, what is
    left of a return is the land. Without a launch point, a slot, or with the autopilot's
    return chosen, no plan: the autopilot's RTL."""
    flown = make_plan([(20.0, 0.0, 9.0), (0.0, 5.0, 0.0)], [22, 13])
    c = column(return_altitude_m=6.0)
    assert c.home_flight(flown, (20.0, 0.0, 9.0), STILL) is None  # no launch point yet
    assert c.return_mode is FlightMode.RETURN
    c.on_ground((3.0, -4.0, 0.5))
    plan = c.home_flight(flown, (20.0, 0.0, 9.0), STILL)
    assert plan is not None and plan.anchored and plan.plan_id == "p1-home-22"
    assert [s.uav_id for s in plan.slots] == [22] and plan.slots[0].offset == (3.0, -4.0, 6.5)
    assert c.homing and c.place == (3.0, -4.0, 6.5) and c.then is FlightMode.LAND
    assert not c.arrived((3.0 + 1.2 * ARRIVED_M, -4.0, 6.5), STILL)
    assert not c.arrived((3.0, -4.0, 6.5), (0.0, -4.8, 0.0))  # passing over it
    assert c.arrived((3.0, -4.0 + 0.9 * ARRIVED_M, 8.0), STILL)  # across: it lands from there
    assert c.homed and not c.homing and c.place is None
    assert c.home_flight(flown, (3.0, -4.0, 6.5), STILL) is None  # flown home already
    assert c.return_mode is FlightMode.LAND
    c.on_ground((3.1, -4.0, 0.5))  # landed: the next flight's launch point
    assert not c.homed and c.home_flight(flown, (20.0, 0.0, 9.0), STILL) is not None
    c.drop()  # the ground's new plan supersedes it
    assert c.place is None and not c.homing

    over = column()
    over.on_ground((0.0, 0.0, 0.0))
    assert over.home_flight(flown, (0.2, 0.1, 4.0), (0.0, 3.0, 0.0)) is not None  # passing
    over.drop()
    assert over.home_flight(flown, (0.2, 0.1, 4.0), STILL) is None  # settled over home: land
    assert over.homed and over.return_mode is FlightMode.LAND

    rtl = column(return_flight="autopilot")
    rtl.on_ground((0.0, 0.0, 0.0))
    assert rtl.home_flight(flown, (20.0, 0.0, 9.0), STILL) is None
    assert rtl.return_mode is FlightMode.RETURN
    no_slot = column()
    no_slot.on_ground((0.0, 0.0, 0.0))
    assert no_slot.home_flight(make_plan([(0.0, 0.0, 2.0)], [5]), (20.0, 0.0, 9.0),
                               STILL) is None
