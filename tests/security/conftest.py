"""Real ``infoswarm router`` processes for the security tests, and what their logs say."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from protocol.encoding import encode
from protocol.messages import Envelope, Header, UavState
from protocol.testing import wait_for

TIMEOUT = 15.0  # a loaded 2-core machine

_boot = iter(range(1, 1 << 30))


def forged_envelope(sender: str, body: object) -> bytes:
    """A well-formed envelope claiming ``sender``: the receive rules would accept it."""
    header = Header(schema_version=1, sender=sender, boot=f"{next(_boot):016x}", seq=0,
                    stamp=time.time())
    return encode(Envelope[type(body)](header=header, body=body))  # type: ignore[misc]


def state_at(uav_id: int, x: float) -> UavState:
    """UAV ``uav_id``'s state at ``x`` east (a value a test can recognise)."""
    return UavState(uav_id=uav_id, position=(x, 2.0, 3.0), velocity=(0.0, 0.0, 0.0),
                    yaw=0.0, stamp=time.time())


def next_marker() -> float:
    """A number no other call returned (to recognise one message among many)."""
    return float(next(_boot))


@dataclass
class RouterProcess:
    endpoint: str
    log: Path
    proc: subprocess.Popen[bytes]

    def log_shows(self, pattern: str, timeout: float = TIMEOUT) -> str:
        rx = re.compile(pattern)

        def found() -> str | None:
            text = re.sub(r"\x1b\[[0-9;]*m", "", self.log.read_text(errors="replace"))
            m = rx.search(text)
            return m.group(0) if m else None

        return wait_for(found, timeout, poll_s=0.05)

    def wait_listening(self, timeout: float = 30.0) -> None:
        host, port = self.endpoint.split("/", 1)[1].rsplit(":", 1)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            assert self.proc.poll() is None, self.log.read_text()[-2000:]
            try:
                with socket.create_connection((host, int(port)), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.05)
        raise TimeoutError(f"router not listening on {self.endpoint}")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


@dataclass
class Routers:
    """Starts routers (``infoswarm router ARGS``, ACL decisions logged) and stops them all."""

    root: Path
    started: list[RouterProcess] = field(default_factory=list)

    def start(self, name: str, endpoint: str, *args: str) -> RouterProcess:
        log = self.root / f"{name}.log"
        with log.open("wb") as out:
            proc = subprocess.Popen(
                [sys.executable, "-m", "infoswarm.cli", "router", "--listen", endpoint,
                 "--log-acl", *args],
                stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            )
        router = RouterProcess(endpoint, log, proc)
        self.started.append(router)
        router.wait_listening()
        return router


@pytest.fixture(scope="module")
def routers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Routers]:
    r = Routers(tmp_path_factory.mktemp("routers"))
    try:
        yield r
    finally:
        for router in reversed(r.started):
            router.stop()
