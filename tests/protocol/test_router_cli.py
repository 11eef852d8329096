"""``infoswarm router`` as a real process, and the deploy/ router config."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from infoswarm.cli import main
from protocol.channels import BoundedQueue, LatestValue
from protocol.keys import GCS, MissionKeys, uav_sender
from protocol.messages import UavState
from protocol.receive import Received
from protocol.testing import free_port, wait_for
from protocol.transport import Qos, Transport, zenoh_config
from protocol.zenoh_settings import ZenohMode, ZenohSettings

KEYS = MissionKeys("test")
ROOT = Path(__file__).resolve().parents[2]
ROUTER_CONFIG = ROOT / "deploy" / "zenoh-router.json5"


class Lines:
    """The stdout lines of a process, read on a thread (no blocking reads in the test)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.queue: BoundedQueue[str] = BoundedQueue(1000)
        self.seen: list[str] = []
        assert proc.stdout is not None
        stream = proc.stdout
        self.thread = threading.Thread(
            target=lambda: [self.queue.put(line.rstrip("\n")) for line in stream], daemon=True
        )
        self.thread.start()

    def wait_for(self, text: str, timeout: float = 10.0) -> str:
        def found() -> str | None:
            self.seen.extend(self.queue.drain())
            return next((line for line in self.seen if text in line), None)

        return wait_for(found, timeout=timeout, poll_s=0.02)


@pytest.fixture
def router_process() -> Iterator[tuple[subprocess.Popen[str], Lines, str]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "infoswarm.cli", "router", "--listen", endpoint,
         "--mission", KEYS.mission],  # plain: tests/security runs it with a fleet's config
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        yield proc, Lines(proc), endpoint
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


@pytest.mark.slow
def test_router_process_relays_clients_reports_tokens_and_stops_on_sigterm(
    router_process: tuple[subprocess.Popen[str], Lines, str],
) -> None:
    proc, lines, endpoint = router_process
    lines.wait_for("listening on " + endpoint)
    client = ZenohSettings(mode=ZenohMode.CLIENT, connect=(endpoint,))
    with Transport.open(client, KEYS, GCS) as gcs, \
            Transport.open(client, KEYS, uav_sender(2)) as uav:
        latest: LatestValue[Received[UavState]] = LatestValue()
        gcs.subscribe(KEYS.state(2), UavState, latest.put)
        pub = uav.publisher(KEYS.state(2), UavState, Qos.STREAM)
        state = UavState(uav_id=2, position=(0.0, 0.0, 5.0), velocity=(0.0, 0.0, 0.0),
                         yaw=0.0, stamp=time.time())
        wait_for(latest.get, every=lambda: pub.put(state))
        uav.declare_alive(KEYS.alive_uav(2))
        lines.wait_for("joined " + KEYS.alive_uav(2))
    lines.wait_for("left   " + KEYS.alive_uav(2))
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    lines.thread.join(timeout=5)
    lines.seen.extend(lines.queue.drain())
    assert lines.seen[-1] == "router stopping"


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--listen", "not-an-endpoint"], "tcp/<host>:<port>"),
        ([], "a router needs at least one 'listen' endpoint"),
        (["--config", "missing.json5"], "config_file = 'missing.json5': Path does not point"),
        (["--config", "missing.toml"], "file not found"),
        (["--config", "a.json5", "--zenoh-config", "b.json5"], "give the Zenoh config once"),
    ],
)
def test_router_refuses_settings_it_cannot_use(
    argv: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["router", *argv]) == 2
    assert words in capsys.readouterr().err


def test_deploy_router_config_is_closed_and_agrees_with_the_generated_one(
    tmp_path: Path,
) -> None:
    """deploy/zenoh-router.json5 listens on TLS only, asks every client for a certificate
    and denies by default; the config ``infoswarm keys`` generates has its settings."""
    from infoswarm.fleetkeys import Fleet
    from protocol.security import router_config

    deploy = zenoh_config(ZenohSettings(mode=ZenohMode.ROUTER, config_file=ROUTER_CONFIG))

    def get(key: str) -> object:
        return json.loads(deploy.get_json(key))

    assert all(str(e).startswith("tls/") for e in get("listen/endpoints"))  # type: ignore[attr-defined]
    assert get("transport/link/tls/enable_mtls") is True
    assert get("transport/link/tls/verify_name_on_connect") is True
    assert get("access_control/enabled") is True
    assert get("access_control/default_permission") == "deny"
    generated = router_config(Fleet(tmp_path), ["tls/0.0.0.0:7447"], identities=["gcs"])
    for key, value in generated["transport"]["link"]["tx"].items():
        assert get(f"transport/link/tx/{key}") == value
    assert get("transport/unicast/max_sessions") == generated["transport"]["unicast"][
        "max_sessions"]
    assert get("scouting/multicast/enabled") is generated["scouting"]["multicast"]["enabled"]


def test_router_refuses_a_zenoh_config_zenoh_cannot_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "router.json5"
    bad.write_text("{ mode: 'router', listen: { endpoints: 7447 } }", encoding="utf-8")
    assert main(["router", "--config", str(bad)]) == 2
    assert "zenoh config failed" in capsys.readouterr().err
