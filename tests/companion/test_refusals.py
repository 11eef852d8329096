"""The rules a mission command must pass (companion.refusals), each with the words the
operator reads, and their order: a pilot's hand, then the link, then the command's own."""

from __future__ import annotations

from dataclasses import replace

import pytest

from companion.lifecycle import Phase
from companion.link.base import FlightMode
from companion.refusals import CommandContext, refusal
from companion.settings import Flavour
from companion.testing import make_plan
from infoswarm.domain.plan import Sensor
from protocol.messages import Command, CommandKind, new_command_id

PLAN = make_plan([(5.0, 0.0, 3.0)], [0], plan_id="p1")
HOLDING = CommandContext(
    uav_id=0, sensor=Sensor.CAMERA, flavour=Flavour.PX4, phase=Phase.HOLDING,
    mode=FlightMode.HOLD, pilot_has_it=False, link_up=True, plan=PLAN, slot=0,
    target_fresh=True, has_position=True)


def cmd(kind: CommandKind, **kw: object) -> Command:
    return Command(command_id=new_command_id(), kind=kind, uav_id=0, **kw)  # type: ignore[arg-type]


def test_a_start_passes_when_everything_is_there() -> None:
    assert refusal(cmd(CommandKind.START_FORMATION), HOLDING) == ""
    assert refusal(cmd(CommandKind.START_FORMATION, plan_id="p1"), HOLDING) == ""


@pytest.mark.parametrize(("change", "words"), [
    ({"phase": Phase.READY}, "cannot start the formation in ready"),
    ({"phase": Phase.ARMED, "flavour": Flavour.ARDUPILOT},
     "ArduPilot flies GUIDED velocities in the air only: take off first"),
    ({"plan": None, "slot": None}, "no plan received"),
    ({"slot": None}, "plan p1 has no slot for UAV 0"),
    ({"sensor": Sensor.LIDAR}, "slot 0 wants a camera, this UAV carries a lidar"),
    ({"target_fresh": False}, "no fresh target estimate"),
    ({"has_position": False}, "no position from the autopilot"),
    ({"link_up": False}, "the autopilot link is down"),
    ({"pilot_has_it": True, "mode": FlightMode.MANUAL},
     "a pilot has the vehicle (manual); hand back: select Hold, send hold"),
])
def test_a_start_is_refused_with_its_reason(change: dict[str, object], words: str) -> None:
    assert refusal(cmd(CommandKind.START_FORMATION), replace(HOLDING, **change)) == words


def test_the_named_plan_and_an_anchored_plan() -> None:
    assert refusal(cmd(CommandKind.START_FORMATION, plan_id="p2"), HOLDING) == (
        "flying plan p1, not p2")
    anchored = PLAN.model_copy(update={"anchored": True})  # the landing formation, a home
    assert refusal(cmd(CommandKind.START_FORMATION),
                   replace(HOLDING, plan=anchored, target_fresh=False)) == ""


def test_the_other_commands_need_their_phase() -> None:
    on_ground = replace(HOLDING, phase=Phase.READY, mode=FlightMode.UNKNOWN)
    assert refusal(cmd(CommandKind.ARM), on_ground) == ""
    assert refusal(cmd(CommandKind.ARM), HOLDING) == "cannot arm in holding"
    assert refusal(cmd(CommandKind.TAKEOFF, altitude_m=5.0), on_ground) == ""
    assert refusal(cmd(CommandKind.TAKEOFF, altitude_m=5.0), HOLDING) == (
        "cannot take off in holding")
    for kind in (CommandKind.HOLD, CommandKind.RETURN):
        assert refusal(cmd(kind), HOLDING) == ""
        assert refusal(cmd(kind), replace(HOLDING, phase=Phase.FAILSAFE)) == ""
        assert refusal(cmd(kind), on_ground) == "not flying (ready)"
    for kind in (CommandKind.LAND, CommandKind.ABORT):  # always taken: down is the safe way
        assert refusal(cmd(kind), on_ground) == ""
        assert refusal(cmd(kind), HOLDING) == ""


def test_a_pilot_hand_comes_first_and_only_the_hand_back_is_taken() -> None:
    pilot = replace(HOLDING, phase=Phase.FAILSAFE, pilot_has_it=True, link_up=False,
                    mode=FlightMode.HOLD)
    assert refusal(cmd(CommandKind.HOLD), pilot) == ""  # the hand-back, even link down
    assert refusal(cmd(CommandKind.LAND), pilot).startswith("a pilot has the vehicle (hold)")
