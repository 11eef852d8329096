"""The autopilot's boot stamps on our clock: the minimum-latency offset, its window, reboots."""

from __future__ import annotations

import numpy as np
import pytest

from companion.link.boot_clock import BootClock


def test_jittered_arrivals_map_back_to_when_the_fix_was_taken() -> None:
    rng = np.random.default_rng(7)
    clock = BootClock(window=250)
    offset = 1234.5  # our monotonic clock minus the autopilot's boot clock
    errors = []
    for k in range(2000):
        boot = 10.0 + 0.02 * k
        latency = 0.0003 + rng.exponential(0.015)  # a loaded receiver: ms to tens of ms
        taken = clock.taken_at(boot, boot + offset + latency)
        if k > 250:
            errors.append(taken - (boot + offset))
    e = np.abs(np.array(errors))
    assert e.max() < 0.002  # within the smallest latencies seen, not the 15 ms mean
    assert np.mean(e) < 0.001


def test_never_after_the_arrival_and_a_reboot_starts_afresh() -> None:
    clock = BootClock(window=10)
    for k in range(20):
        assert clock.taken_at(100.0 + k, 500.0 + k + 0.01) == pytest.approx(500.0 + k + 0.01)
    # rebooted: boot time starts at 0 again, with a new offset
    t = clock.taken_at(0.5, 530.0)
    assert t == 530.0
    assert clock.taken_at(0.52, 530.03) == pytest.approx(530.02)


def test_the_window_follows_a_drift() -> None:
    clock = BootClock(window=50)
    for k in range(1000):
        boot = 0.02 * k
        drift = 1e-3 * boot  # our clock runs 0.1% fast: 20 ms over 20 s
        taken = clock.taken_at(boot, boot + drift + 0.0005)
    assert taken == pytest.approx(boot + drift + 0.0005, abs=0.002)
