"""The fleet harness and ``infoswarm mock`` as an operator runs it."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pymap3d
import pytest
from mock_client import Client
from pymavlink.dialects.v20 import common as mav

from infoswarm.cli import main
from sim_bridge.mock import (
    Flavour,
    FleetStateError,
    MockFleet,
    MockSettings,
    free_port_block,
)
from sim_bridge.mock.enums import MavCmd, MavResult, MsgId


@pytest.mark.slow
def test_homes_differ_and_ports_follow_px4_sitl() -> None:
    base = free_port_block(3)
    with MockFleet.start(count=3, base_port=base) as fleet:
        homes = fleet.homes
        assert len({(h.lat, h.lon, h.alt) for h in homes}) == 3
        east = pymap3d.geodetic2ned(
            homes[2].lat, homes[2].lon, homes[0].alt, homes[0].lat, homes[0].lon, homes[0].alt
        )[1]
        assert east == pytest.approx(2 * fleet.settings.home_spacing_m, abs=1e-6)
        for i in range(3):
            assert fleet.client_address(i) == ("127.0.0.1", base + i)
            assert fleet.sysid(i) == 1 + i
            with Client(base + i, target_system=1 + i) as c:
                hb = c.wait("HEARTBEAT")
                assert c.conn.target_system == 1 + i and hb.autopilot == 12
                t = fleet.truth(i)
                assert (t.lat, t.lon, t.alt) == pytest.approx(
                    (homes[i].lat, homes[i].lon, homes[i].alt)
                )


def test_vehicle_answers_whoever_talks_to_it() -> None:
    homes = [(-35.363261, 149.165230, 584.0)]  # ArduPilot SITL's CMAC, as a tuple
    with MockFleet.start(count=1, base_port=0, homes=homes) as fleet:
        assert fleet.client_address(0) is None  # base port 0: it waits to be spoken to
        host, port = fleet.address(0)
        with Client(0, url=f"udpout:{host}:{port}") as c:  # a client that speaks first
            assert c.command(MavCmd.REQUEST_MESSAGE, MsgId.HOME_POSITION) == MavResult.ACCEPTED
            home = c.wait("HOME_POSITION")
            assert home.latitude == round(homes[0][0] * 1e7)
            assert fleet.client_address(0) == ("127.0.0.1", c.conn.port.getsockname()[1])


def test_set_message_interval_changes_the_stream_rate() -> None:
    port = free_port_block(1)
    with MockFleet.start(count=1, base_port=port) as fleet, Client(port) as c:
        c.wait("HEARTBEAT")
        assert c.command(MavCmd.SET_MESSAGE_INTERVAL, MsgId.ATTITUDE, 200_000) == MavResult.ACCEPTED
        c.wait("ATTITUDE")
        t0 = time.monotonic()
        n = 0
        while time.monotonic() - t0 < 1.0:
            if c.conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.1) is not None:
                n += 1
        assert 3 <= n <= 7  # 5 Hz
        assert fleet.alive


def test_lifecycle_is_explicit() -> None:
    fleet = MockFleet.start(count=1, base_port=0)
    with pytest.raises(FleetStateError):
        fleet.start_thread()
    fleet.close()
    assert not fleet.alive
    with pytest.raises(FleetStateError):
        fleet.start_thread()
    with pytest.raises(ValueError, match="homes"):
        MockFleet(count=2, base_port=0, homes=[MockSettings().home])


@pytest.mark.slow
def test_ardupilot_flavour_over_udp() -> None:
    port = free_port_block(1)
    settings = MockSettings(flavour=Flavour.ARDUPILOT)
    with (
        MockFleet.start(count=1, base_port=port, settings=settings, speed=2.0) as fleet,
        Client(port) as c,
    ):
        hb = c.wait("HEARTBEAT")
        assert hb.autopilot == 3 and hb.custom_mode == 0  # ARDUPILOTMEGA, STABILIZE
        assert c.command(MavCmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == MavResult.FAILED
        assert c.command(MavCmd.DO_SET_MODE, 1, 4) == MavResult.ACCEPTED  # GUIDED
        assert c.command(MavCmd.COMPONENT_ARM_DISARM, 1) == MavResult.ACCEPTED
        assert c.command(MavCmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == MavResult.ACCEPTED
        assert fleet.wait_until(lambda f: f.truth(0).position_ned[2] < -2.8, 10.0)
        c.velocity(1.0, 0.0, 0.0)  # one velocity setpoint, then silence
        assert fleet.wait_until(lambda f: f.truth(0).velocity_ned[0] > 0.9, 3.0)
        assert fleet.wait_until(lambda f: abs(f.truth(0).velocity_ned[0]) < 0.05, 6.0)
        assert fleet.truth(0).mode_name == "GUIDED"  # stopped after 3 s, still GUIDED


def test_cli_refuses_bad_settings_naming_the_field(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["mock", "--set", "flight.offboard_loss_timeout_s=0"]) == 2
    err = capsys.readouterr().err
    assert "flight.offboard_loss_timeout_s = 0: must be > 0.0" in err
    assert main(["mock", "--count", "0"]) == 2
    assert "--count" in capsys.readouterr().err
    assert main(["mock", "--count", "10", "--set", "first_sysid=250"]) == 2
    assert "system ids <= 255" in capsys.readouterr().err
    assert main(["mock", "--set", "host=localhost"]) == 2
    assert "host = 'localhost': must be an IPv4 address" in capsys.readouterr().err
    with pytest.raises(ValueError, match="system id 255"):
        MockFleet(count=10, settings=MockSettings(first_sysid=250))
    assert main(["mock", "--world-priority", "-21"]) == 2
    assert "--world-priority = -21: must be within [-20, 19]" in capsys.readouterr().err


def test_world_priority_sets_the_nice_value_or_says_why_not() -> None:
    """In a child (the test's own priority stays): a higher nice value is always allowed;
    a lower one than the child's is refused to an unprivileged process and said so."""
    code = (
        "import os; from sim_bridge.mock_cli import world_priority as w; "
        "print(w(7)); print(os.getpriority(os.PRIO_PROCESS, 0)); "
        "os.setuid(65534) if os.getuid() == 0 else None; print(w(3))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=30, start_new_session=True).stdout.splitlines()
    assert out[0].startswith("world priority: nice 7") and out[1] == "7"
    assert "nice 3 refused" in out[2] and "run at nice 7" in out[2]


def test_world_priority_sets_its_scheduling_groups_nice_when_it_leads_its_session() -> None:
    """With Linux's autogroup the processor is shared between sessions' groups first: a
    process alone in its session (as the demo starts the mock) sets its group's nice value
    too; one that shares its session (started from a shell) leaves the group as it is."""
    from infoswarm.scheduling import AUTOGROUP, AUTOGROUP_ENABLED

    if not (AUTOGROUP.exists() and AUTOGROUP_ENABLED.read_text().strip() == "1"):
        pytest.skip("this kernel has no autogroup: a process's nice value is what counts")
    # A session that was never given a group of its own (a container's, CI's) is in the
    # kernel's default group, whose /proc/self/autogroup reads empty: its "nice" is "".
    code = (
        "from pathlib import Path; from sim_bridge.mock_cli import world_priority as w; "
        "print(w(5)); print(' '.join(Path('/proc/self/autogroup').read_text().split()[-1:]))"
    )
    alone = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True, timeout=30, start_new_session=True).stdout.splitlines()
    assert alone[0].startswith("world priority: nice 5 and its scheduling group's;"), alone
    assert alone[1] == "5"
    ours = " ".join(AUTOGROUP.read_text().split()[-1:])
    shared = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True, timeout=30).stdout.split("\n")
    assert "scheduling group left as it is" in shared[0], shared
    assert shared[1] == ours == " ".join(AUTOGROUP.read_text().split()[-1:])


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_cli_serves_vehicles_and_stops_cleanly(sig: signal.Signals) -> None:
    base = free_port_block(2)
    cmd = [
        sys.executable,
        "-m",
        "infoswarm.cli",
        "mock",
        "--count",
        "2",
        "--base-port",
        str(base),
        "--seed",
        "3",
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert proc.stdout is not None
        header = [proc.stdout.readline() for _ in range(5)]
        assert "2 px4 vehicle(s)" in header[0]
        assert f"127.0.0.1:{base + 1}" in header[3]
        with Client(base + 1, target_system=2) as c:
            c.wait("HEARTBEAT", timeout=5.0)
            assert c.command(MavCmd.COMPONENT_ARM_DISARM, 1) == MavResult.ACCEPTED
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=10.0)
        assert proc.returncode == 0, err
        assert "stopped after" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_px4_takeoff_before_arming_waits_for_arming() -> None:
    # NaN in param7 means "the default altitude"; PX4 takes the mode even when disarmed
    port = free_port_block(1)
    with MockFleet.start(count=1, base_port=port) as fleet, Client(port) as c:
        c.wait("HEARTBEAT")
        assert c.command(MavCmd.NAV_TAKEOFF, *([math.nan] * 7)) == MavResult.ACCEPTED
        assert fleet.truth(0).mode_name == "AUTO.TAKEOFF"
        assert not fleet.truth(0).armed  # PX4: the climb starts once armed


def test_cli_config_file_errors_name_the_section_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "mock.toml"
    path.write_text('[mock]\nflavour = "ardupilot"\n[mock.flight]\ntau_s = -1.0\n')
    assert main(["mock", "--config", str(path)]) == 2
    assert "flight.tau_s = -1.0: must be > 0.0" in capsys.readouterr().err


def test_two_clients_both_get_telemetry_and_only_the_asker_gets_the_ack() -> None:
    port = free_port_block(1)
    with MockFleet.start(count=1, base_port=port) as fleet, Client(port) as companion:
        companion.wait("HEARTBEAT")
        host, vehicle_port = fleet.address(0)
        with Client(0, url=f"udpout:{host}:{vehicle_port}") as observer:
            assert observer.command(MavCmd.GET_MESSAGE_INTERVAL, MsgId.ATTITUDE) == 0
            seen = observer.wait("LOCAL_POSITION_NED").time_boot_ms
            # the listening companion keeps getting fresh telemetry too
            while companion.wait("LOCAL_POSITION_NED").time_boot_ms <= seen:
                pass
            assert companion.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3) is None
            assert fleet.client_address(0) == ("127.0.0.1", observer.conn.port.getsockname()[1])
        assert fleet.link(0).counters().dropped == {}


def test_the_settings_example_in_the_docs_loads(tmp_path: Path) -> None:
    import re

    from infoswarm.config import load_settings

    doc = (Path(__file__).parents[2] / "docs" / "mock.md").read_text()
    match = re.search(r"```toml\n(.*?)```", doc, re.S)
    assert match is not None
    path = tmp_path / "example.toml"
    path.write_text(match.group(1))
    s = load_settings(MockSettings, path, [], section="mock")
    assert s.flight.offboard_loss_action == "land" and s.faults.loss == 0.05


def test_a_stalled_step_skips_ahead_and_the_boot_clock_keeps_to_the_wall() -> None:
    """A busy machine stalls the loop for 0.6 s twice: the vehicles' clocks (what
    ``time_boot_ms`` says) stay with the wall clock, the step after the stall is stamped as
    of its schedule, and what a client hears of the boot time maps to the wall with one
    offset throughout (a boot clock that slowed would shift every looked-up pose)."""
    port = free_port_block(1)
    stalls = {40: 0.6, 90: 0.6}  # step number -> seconds of stall
    fleet = MockFleet(count=1, base_port=port)

    def busy() -> None:
        time.sleep(stalls.pop(fleet.steps, 0.0))

    fleet.step_hooks.append(busy)
    with Client(port) as c:
        fleet.start_thread()
        t_start = time.monotonic()
        offsets = []
        while time.monotonic() - t_start < 3.5:
            msg = c.conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.1)
            if msg is not None:
                offsets.append(time.monotonic() - msg.time_boot_ms / 1000.0)
        wall = time.monotonic() - t_start
        assert fleet.overruns >= 2
        # simulated time kept up with the wall (within a few steps), the stalls included
        assert fleet.time == pytest.approx(wall, abs=0.15)
        # the offset boot -> wall: its smallest value before the stalls is its smallest
        # after them (a slowed clock would add 0.6 s per stall)
        early, late = min(offsets[:20]), min(offsets[-50:])
        assert abs(late - early) < 0.03
    fleet.close()


def test_a_late_step_is_caught_up_at_once_not_step_by_step() -> None:
    """A stall of a tenth of a second, shorter than any timeout: the step after it takes
    the missed steps at once and the loop is back on schedule, rather than running late
    steps one by one (each sending telemetry long after the instant it is stamped with,
    which a companion's boot clock would take for link latency and put every fix late)."""
    stalls = {40: 0.15, 90: 0.15}
    fleet = MockFleet(count=1, base_port=0)

    def busy() -> None:
        time.sleep(stalls.pop(fleet.steps, 0.0))

    fleet.step_hooks.append(busy)
    fleet.start_thread()
    try:
        assert fleet.wait_until(lambda f: f.steps > 150, timeout=10.0)
    finally:
        fleet.close()
    period = 1.0 / fleet.settings.physics_rate_hz
    late = [x > 2 * period for x in fleet.tick_lateness]
    runs, run = [], 0
    for x in late:
        run = run + 1 if x else 0
        runs.append(run)
    assert sum(late) >= 2  # both stalls were seen
    # each stall makes one late step (two if the machine is loaded just then); stepping on
    # late would make some seven in a row (0.15 s / 20 ms)
    assert max(runs) <= 2, late
    assert fleet.time == pytest.approx(fleet.steps / fleet.settings.physics_rate_hz)


def test_each_vehicle_sends_its_telemetry_first_in_turn() -> None:
    """The vehicles' telemetry of one step leaves one after another; the order turns by one
    each step, so that no vehicle's fixes always arrive last, a fixed extra delay after the
    instant they are stamped with (which a companion's boot clock would take for latency)."""
    count = 4
    with MockFleet.start(count=count, base_port=0) as fleet:
        listener = mav.MAVLink(None)
        with Client(0, url="udpin:127.0.0.1:0") as c:
            sock = c.conn.port
            ping = mav.MAVLink(None, srcSystem=245, srcComponent=190)
            for i in range(count):  # speak to each, so that each sends here
                sock.sendto(ping.heartbeat_encode(6, 8, 0, 0, 0).pack(ping), fleet.address(i))
            firsts: dict[int, int] = {}  # time_boot_ms -> the vehicle heard first at it
            deadline = time.monotonic() + 5.0
            while len(firsts) < 4 * count and time.monotonic() < deadline:
                sock.settimeout(0.5)
                data = sock.recv(65536)
                for msg in listener.parse_buffer(data) or []:
                    if msg.get_type() == "GLOBAL_POSITION_INT":
                        firsts.setdefault(msg.time_boot_ms, msg.get_srcSystem())
    steps = sorted(firsts)[2:]  # after every vehicle had heard us
    assert len(steps) >= 2 * count
    heard_first = [firsts[t] for t in steps]  # (a loaded machine's skipped steps jump the turn)
    assert set(heard_first) == {fleet.sysid(i) for i in range(count)}, heard_first


def test_the_loop_wakes_twice_a_step_however_many_datagrams_come() -> None:
    """Four vehicles each sent 500 heartbeats a second (2000 datagrams a second, as a swarm's
    setpoints come): the loop reads them twice a step (a quarter period before it and at
    it), so its thread wakes about twice a step, not once per datagram; every datagram is
    still taken in. (Waking for each as it came: 653 wake-ups in 55 steps.)"""
    count, rate_hz, seconds = 4, 500.0, 1.0
    with MockFleet.start(count=count, base_port=0) as fleet:
        assert fleet._thread is not None and fleet._thread.native_id is not None
        status = Path(f"/proc/self/task/{fleet._thread.native_id}/status")

        def wakes() -> int:
            line = next(x for x in status.read_text().splitlines()
                        if x.startswith("voluntary_ctxt_switches"))
            return int(line.split()[1])

        def received(f: MockFleet) -> int:
            return sum(f.link(i).counters().received.get("HEARTBEAT", 0) for i in range(count))

        ping = mav.MAVLink(None, srcSystem=245, srcComponent=190)
        frame = ping.heartbeat_encode(6, 8, 0, 0, 0).pack(ping)
        with Client(0, url="udpin:127.0.0.1:0") as c:
            sock = c.conn.port
            steps0, wakes0, sent = fleet.steps, wakes(), 0
            start = time.monotonic()
            while (elapsed := time.monotonic() - start) < seconds:
                for i in range(count):
                    sock.sendto(frame, fleet.address(i))
                sent += count
                time.sleep(max(0.0, sent / count / rate_hz - elapsed))
            woke, steps = wakes() - wakes0, fleet.steps - steps0
            assert fleet.wait_until(lambda f: received(f) == sent, timeout=5.0), (
                received(fleet), sent)
    assert sent >= 0.8 * count * rate_hz * seconds
    assert woke <= 3 * steps + 3, (woke, steps, sent)
