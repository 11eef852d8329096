"""The lifecycle table: allowed transitions happen, logged and heard; others are refused."""

from __future__ import annotations

import itertools
import logging

import pytest

from companion.errors import LifecycleError
from companion.lifecycle import ALLOWED, Lifecycle, Phase, Transition


def test_every_phase_has_a_row_and_no_self_loops() -> None:
    assert set(ALLOWED) == set(Phase)
    for phase, targets in ALLOWED.items():
        assert phase not in targets


def test_every_phase_is_reachable_from_the_start() -> None:
    seen = {Phase.WAITING_FOR_LINK}
    frontier = [Phase.WAITING_FOR_LINK]
    while frontier:
        for nxt in ALLOWED[frontier.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                frontier.append(nxt)
    assert seen == set(Phase)


def test_a_flight_is_a_path_of_the_table(caplog: pytest.LogCaptureFixture) -> None:
    life = Lifecycle(now=0.0)
    heard: list[Transition] = []
    life.on_transition(heard.append)
    path = [Phase.READY, Phase.ARMED, Phase.TAKING_OFF, Phase.HOLDING, Phase.IN_FORMATION,
            Phase.FAILSAFE, Phase.HOLDING, Phase.LANDING, Phase.LANDED, Phase.READY]
    with caplog.at_level(logging.INFO, logger="companion.lifecycle"):
        for t, phase in enumerate(path, start=1):
            life.to(phase, now=float(t), reason=f"step {t}")
    assert life.phase is Phase.READY and life.since == float(len(path))
    assert [c.phase for c in heard] == path
    assert [c.previous for c in heard] == [Phase.WAITING_FOR_LINK, *path[:-1]]
    assert life.transitions == len(path)
    assert sum("lifecycle" in r.getMessage() for r in caplog.records) == len(path)


@pytest.mark.parametrize(
    ("start", "wanted"),
    [(a, b) for a, b in itertools.product(Phase, Phase) if b not in ALLOWED[a]],
)
def test_refused_transitions_change_nothing(start: Phase, wanted: Phase) -> None:
    life = Lifecycle(now=0.0)
    life._phase = start  # place the machine; the table is what is under test
    with pytest.raises(LifecycleError, match=f"{start.value} -> {wanted.value}"):
        life.to(wanted, now=1.0, reason="test")
    assert life.phase is start and life.transitions == 0


def test_ground_phases_fall_back_to_waiting_and_airborne_to_failsafe() -> None:
    for phase in (Phase.READY, Phase.ARMED, Phase.LANDED):
        assert Phase.WAITING_FOR_LINK in ALLOWED[phase]
    for phase in (Phase.TAKING_OFF, Phase.IN_FORMATION, Phase.HOLDING, Phase.LANDING):
        assert Phase.FAILSAFE in ALLOWED[phase]
        assert Phase.WAITING_FOR_LINK not in ALLOWED[phase]
