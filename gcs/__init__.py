"""The ground service: planning (pure math, no I/O), slot assignment and the mission."""
