"""The companion's sensor seam: detections in from a local detector, out on the UAV's key.

- :mod:`.datagram`: the local detector interface's message (UDP JSON on 127.0.0.1);
- :mod:`.source`: :class:`~.source.DetectionSource`, and the UDP source a real detector (or
  ``sim_bridge``'s simulated sensor) writes to;
- :mod:`.pose`: the UAV's pose history from its own telemetry, interpolated at an exposure;
- :mod:`.publisher`: each measurement with its pose, published as a
  :class:`~infoswarm.domain.detection.Detection` on ``<p>/uav/<id>/detection``.

The contract is docs/perception.md.
"""
