"""``infoswarm mock --sensors`` as its own process: the truth over a Zenoh router in, each
vehicle's detections out as UDP JSON on its port (as a companion would receive them)."""

from __future__ import annotations

import selectors
import socket
import subprocess
import sys
import threading
import time

import pytest

from companion.sensing.datagram import DetectorDatagram
from infoswarm.domain.detection import CameraMeasurement
from protocol.keys import SIM, MissionKeys
from protocol.messages import TargetEstimate
from protocol.testing import LoopbackNet
from protocol.transport import Qos
from protocol.zenoh_settings import ZenohMode, ZenohSettings
from sim_bridge.mock import free_port_block


def test_the_mock_sends_each_vehicles_detections_to_its_port() -> None:
    net = LoopbackNet(MissionKeys("mocksense"))
    socks: list[socket.socket] = []
    proc = None
    stop = threading.Event()
    try:
        net.listener(None, mode=ZenohMode.ROUTER)
        sim = net.open(ZenohSettings(mode=ZenohMode.CLIENT, connect=(net.endpoint,)), SIM)
        pub = sim.publisher(sim.keys.sim_truth, TargetEstimate, Qos.CONTROL)
        # vehicle 0 on the ground faces north: the target 8 m north of it is in view;
        # vehicle 1 (5 m east) sees it 32 deg off its axis, outside the 50 deg HFOV
        target = (0.0, 8.0, 0.2)

        def truth() -> None:
            while not stop.wait(0.05):
                pub.put(TargetEstimate(position=target, velocity=(0.0, 0.0, 0.0),
                                       stamp=time.time()))

        threading.Thread(target=truth, daemon=True).start()
        base = free_port_block(2)
        sel = selectors.DefaultSelector()
        for i in range(2):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", base + i))
            s.setblocking(False)
            socks.append(s)
            sel.register(s, selectors.EVENT_READ, i)
        proc = subprocess.Popen(
            [sys.executable, "-m", "infoswarm.cli", "mock", "--count", "2",
             "--sensors", "camera", "--detection-base-port", str(base),
             "--zenoh-connect", net.endpoint, "--mission", "mocksense"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        got: dict[int, list[DetectorDatagram]] = {0: [], 1: []}
        deadline = time.monotonic() + 60.0
        while len(got[0]) < 60 and time.monotonic() < deadline:
            for key, _ in sel.select(0.5):
                data = socks[key.data].recv(2048)
                got[key.data].append(DetectorDatagram.model_validate_json(data))
        assert len(got[0]) >= 60, (got, proc.poll())
        assert got[1] == []
        m = got[0][-1].measurement
        assert isinstance(m, CameraMeasurement)
        assert m.u_px == pytest.approx(640.0, abs=15.0)  # on the axis, 6 px^2 of noise
        stamps = [d.exposure_unix for d in got[0]]
        assert stamps == sorted(stamps) and abs(stamps[-1] - time.time()) < 2.0
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        assert 20.0 < rate < 32.0  # 30 Hz, p_d 0.95
    finally:
        stop.set()
        if proc is not None:
            proc.terminate()
            out, _ = proc.communicate(timeout=20)
            assert proc.returncode == 0, out
            assert "simulated sensors:" in out
        for s in socks:
            s.close()
        net.close_all()
