"""The setpoint guard: nothing non-finite, nothing over the limits, never across the fence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.guard import guard_setpoint
from companion.settings import GeofenceSettings, LimitSettings

LIMITS = LimitSettings(max_speed_m_s=5.0, max_climb_m_s=3.0, max_descent_m_s=1.5)
FENCE = GeofenceSettings(radius_m=100.0, floor_m=1.0, ceiling_m=50.0, lookahead_s=1.0)

vec = st.lists(st.floats(-50, 50), min_size=3, max_size=3).map(np.array)
pos = st.tuples(st.floats(-150, 150), st.floats(-150, 150), st.floats(-10, 60)).map(np.array)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_is_refused(bad: float) -> None:
    p = np.array([0.0, 0.0, 10.0])
    assert guard_setpoint(np.array([1.0, bad, 0.0]), 0.0, p, LIMITS, FENCE) is None
    assert guard_setpoint(np.ones(3), bad, p, LIMITS, FENCE) is None
    assert guard_setpoint(np.ones(3), 0.0, np.array([0.0, bad, 10.0]), LIMITS, FENCE) is None


def test_inside_and_slow_passes_unchanged() -> None:
    v = np.array([1.0, -2.0, 0.5])
    out = guard_setpoint(v, 0.3, np.array([10.0, 10.0, 20.0]), LIMITS, FENCE)
    assert out is not None and not out.clamped
    np.testing.assert_array_equal(out.velocity_enu, v)


def test_speed_limit_keeps_direction() -> None:
    v = np.array([30.0, 40.0, 0.0])
    out = guard_setpoint(v, 0.0, np.array([0.0, 0.0, 20.0]), LIMITS, FENCE)
    assert out is not None and out.clamped
    np.testing.assert_allclose(out.velocity_enu, [3.0, 4.0, 0.0])


@given(v=vec, p=pos, yaw=st.floats(-10, 10))
def test_limits_and_fence_hold(v: np.ndarray, p: np.ndarray, yaw: float) -> None:
    out = guard_setpoint(v, yaw, p, LIMITS, FENCE)
    assert out is not None
    w = np.array(out.velocity_enu)
    assert np.all(np.isfinite(w))
    assert np.linalg.norm(w) <= LIMITS.max_speed_m_s + 1e-9
    assert -LIMITS.max_descent_m_s - 1e-9 <= w[2] <= LIMITS.max_climb_m_s + 1e-9
    t = FENCE.lookahead_s
    # one lookahead ahead, the vehicle is no further outside any boundary than it is now
    q = p + w * t
    assert q[2] <= max(FENCE.ceiling_m, p[2]) + 1e-9
    assert q[2] >= min(FENCE.floor_m, p[2]) - 1e-9
    r = math.hypot(p[0], p[1])
    if r > 1e-9:
        outward = (w[0] * p[0] + w[1] * p[1]) / r
        assert r + outward * t <= max(FENCE.radius_m, r) + 1e-9


def test_outside_the_fence_only_comes_back() -> None:
    p = np.array([120.0, 0.0, 60.0])  # beyond the radius and above the ceiling
    out = guard_setpoint(np.array([2.0, 1.0, 1.0]), 0.0, p, LIMITS, FENCE)
    assert out is not None
    np.testing.assert_allclose(out.velocity_enu, [0.0, 1.0, 0.0], atol=1e-12)
    back = guard_setpoint(np.array([-2.0, 0.0, -1.0]), 0.0, p, LIMITS, FENCE)
    assert back is not None
    np.testing.assert_allclose(back.velocity_enu, [-2.0, 0.0, -1.0])


def test_on_the_ground_may_climb_but_not_descend() -> None:
    p = np.array([0.0, 0.0, 0.0])  # below the 1 m floor
    up = guard_setpoint(np.array([0.0, 0.0, 2.0]), 0.0, p, LIMITS, FENCE)
    down = guard_setpoint(np.array([0.0, 0.0, -1.0]), 0.0, p, LIMITS, FENCE)
    assert up is not None and up.velocity_enu[2] == 2.0
    assert down is not None and down.velocity_enu[2] == 0.0
