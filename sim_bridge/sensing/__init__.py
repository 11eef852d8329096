"""The simulated sensors: a pure model (:mod:`.model`) and the mock vehicle's driver that
sends its detections to each companion's local detection port (:mod:`.driver`)."""
