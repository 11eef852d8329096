"""The ground's planner thread: results and errors come back, and on Linux the thread (and
only it) runs at the lower priority."""

from __future__ import annotations

import sys
import threading

import pytest
from pydantic import ValidationError

from gcs.planner_thread import MAX_NICE, PlannerThread, thread_nice
from gcs.settings import GroundSettings
from infoswarm.errors import InfoswarmError


def _where() -> tuple[int, int]:
    return threading.get_native_id(), thread_nice()


def test_the_result_and_the_error_come_back_from_the_planners_thread() -> None:
    planner = PlannerThread(nice=0)
    try:
        assert planner.run(lambda a, b=0: a + b, 2, b=3) == 5
        tid, _ = planner.run(_where)
        assert tid != threading.get_native_id()

        def fails() -> None:
            raise InfoswarmError("no UAV online to plan for")

        with pytest.raises(InfoswarmError, match="no UAV online"):
            planner.run(fails)
        assert planner.run(lambda: "still there") == "still there"
    finally:
        planner.close()


@pytest.mark.skipif(sys.platform != "linux", reason="per-thread nice values are Linux's")
@pytest.mark.parametrize("nice", [0, 5, MAX_NICE])
def test_only_the_planners_thread_is_lowered(nice: int) -> None:
    base = thread_nice()
    planner = PlannerThread(nice=nice)
    try:
        _, lowered = planner.run(_where)
        assert lowered == min(MAX_NICE, base + nice)
        assert thread_nice() == base  # the caller (the mission loop) keeps its priority
        seen: list[int] = []
        other = threading.Thread(target=lambda: seen.append(thread_nice()))
        other.start()
        other.join()
        assert seen == [base]  # and so do threads started afterwards
    finally:
        planner.close()


def test_a_nice_out_of_range_is_refused() -> None:
    with pytest.raises(ValueError, match=r"0\.\.19"):
        PlannerThread(nice=20)
    with pytest.raises(ValidationError, match="planner_nice"):
        GroundSettings(planner_nice=-1)
