"""Why a mission command cannot be carried out now (pure: no I/O, no clock).

The daemon answers every command with an acknowledgement; a command that cannot be done
is refused with the reason the operator reads (the ground counts refusals and logs their
words). The rules, in order: a pilot's hand first (only the hand-back's hold is taken),
the autopilot link, then the command's own: the lifecycle phase it needs, and for a start
of the formation the plan (received, the one named, a slot for this UAV wanting the sensor
it carries), a fresh target estimate unless the plan is anchored, and the UAV's own
position.
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.lifecycle import AIRBORNE, Phase
from companion.link.base import FlightMode
from companion.settings import Flavour
from infoswarm.domain.plan import Plan, Sensor
from protocol.messages import Command, CommandKind

ARMABLE = frozenset({Phase.READY, Phase.ARMED})
TAKES_OFF = frozenset({Phase.READY, Phase.ARMED, Phase.LANDED})
STARTS = frozenset({Phase.ARMED, Phase.LANDED, Phase.TAKING_OFF, Phase.HOLDING,
                    Phase.IN_FORMATION})


@dataclass(frozen=True)
class CommandContext:
    """What the rules look at, as of this tick."""

    uav_id: int
    sensor: Sensor  # the sensor this UAV carries
    flavour: Flavour
    phase: Phase
    mode: FlightMode  # the autopilot's
    pilot_has_it: bool
    link_up: bool
    plan: Plan | None
    slot: int | None  # this UAV's slot in ``plan``
    target_fresh: bool
    has_position: bool


def refusal(cmd: Command, c: CommandContext) -> str:
    """Why ``cmd`` cannot be done now ('' if it can)."""
    if c.pilot_has_it:
        if cmd.kind is CommandKind.HOLD and c.mode is FlightMode.HOLD:
            return ""  # the hand-back: the pilot selected Hold, the operator takes it
        return f"a pilot has the vehicle ({c.mode}); hand back: select Hold, send hold"
    if not c.link_up:
        return "the autopilot link is down"
    kind, phase = cmd.kind, c.phase
    if kind is CommandKind.ARM and phase not in ARMABLE:
        return f"cannot arm in {phase}"
    if kind is CommandKind.TAKEOFF and phase not in TAKES_OFF:
        return f"cannot take off in {phase}"
    if kind is CommandKind.START_FORMATION:
        return _start_refusal(cmd, c)
    if kind in (CommandKind.HOLD, CommandKind.RETURN) and not (
            phase in AIRBORNE or phase is Phase.FAILSAFE):
        return f"not flying ({phase})"
    return ""


def _start_refusal(cmd: Command, c: CommandContext) -> str:
    if c.phase not in STARTS:
        return f"cannot start the formation in {c.phase}"
    if c.flavour is Flavour.ARDUPILOT and c.phase in (Phase.ARMED, Phase.LANDED):
        return "ArduPilot flies GUIDED velocities in the air only: take off first"
    plan = c.plan
    if plan is None:
        return "no plan received"
    if cmd.plan_id is not None and cmd.plan_id != plan.plan_id:
        return f"flying plan {plan.plan_id}, not {cmd.plan_id}"
    if c.slot is None:
        return f"plan {plan.plan_id} has no slot for UAV {c.uav_id}"
    wanted = plan.slots[c.slot].sensor
    if wanted is not c.sensor:
        return f"slot {c.slot} wants a {wanted}, this UAV carries a {c.sensor}"
    if not (c.target_fresh or plan.anchored):  # an anchored plan needs no estimate
        return "no fresh target estimate"
    if not c.has_position:
        return "no position from the autopilot"
    return ""
