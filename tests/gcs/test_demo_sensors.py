"""The demo's wiring of the perception seam: the mock's sensors match the companions'
sensors, and vehicle i's detections go to companion i's detector port (both parsed back
with the real command lines' parsers)."""

from __future__ import annotations

import argparse
from pathlib import Path

from companion import cli as companion_cli
from companion.settings import CompanionSettings
from gcs.demo import DemoSettings, DemoStack
from infoswarm.config import load_settings
from sim_bridge import mock_cli


def _parse(configure: object, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    configure(parser)  # type: ignore[operator]
    return parser.parse_args(argv)


def test_vehicle_i_sends_to_companion_i_with_the_same_sensor(tmp_path: Path) -> None:
    settings = DemoSettings(uavs=7, lidars=2)
    stack = DemoStack(settings, tmp_path)
    mock_args = _parse(mock_cli.configure, ["--count", "7", *stack.sensor_args()])
    sensors = mock_args.sensors.split(",")
    assert sensors == [settings.sensor_of(i).value for i in range(7)]
    assert sensors.count("lidar") == 2
    assert mock_args.zenoh_connect == stack.router_endpoint
    assert mock_args.mission == settings.mission
    for i in range(7):
        argv = stack.companion_argv(i)
        args = _parse(companion_cli.configure, argv[argv.index("companion") + 1:])
        c = load_settings(CompanionSettings, None, companion_cli._overrides(args),
                          section="companion")
        assert c.sensor.value == sensors[i]
        assert c.detections.enabled
        assert c.detections.udp_port == mock_args.detection_base_port + i


def test_without_sensors_nothing_is_wired(tmp_path: Path) -> None:
    stack = DemoStack(DemoSettings(uavs=2, sensors=False), tmp_path)
    assert stack.sensor_args() == []
    assert "--detection-port" not in stack.companion_argv(1)
