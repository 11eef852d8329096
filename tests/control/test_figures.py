"""The error-evolution figure tells LiDARs (solid) from cameras (dashed), as the paper's."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from companion.control import preset
from infoswarm.domain.plan import Plan, Sensor
from sim_bridge.simulator import ScenarioSettings, simulate
from sim_bridge.simulator.figures import errors_figure, trajectories_figure
from sim_bridge.simulator.metrics import position_errors


def test_error_lines_are_styled_by_sensor_and_carry_the_errors(fixture_plan: Plan) -> None:
    r = simulate(fixture_plan, preset("default"), ScenarioSettings(duration_s=2.0))
    fig = errors_figure(r, "t")
    try:
        err = position_errors(r)
        for axis, ax in enumerate(fig.axes):
            lines = ax.get_lines()
            assert len(lines) == fixture_plan.size
            for k, line in enumerate(lines):
                lidar = fixture_plan.slots[k].sensor is Sensor.LIDAR
                assert line.get_linestyle() == ("-" if lidar else "--")
                np.testing.assert_array_equal(line.get_ydata(), err[:, k, axis])
        assert trajectories_figure(r, "t").axes  # builds too
    finally:
        plt.close("all")
