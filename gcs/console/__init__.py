"""The operator's web console: the swarm on a map, live or replayed, with its controls.

- :mod:`gcs.console.view`: what the page shows, one JSON frame, a pure function of the state;
- :mod:`gcs.console.live`: the state taken from the ground service's loop at the push rate;
- :mod:`gcs.console.replay`: the same frames from a mission log, at any time;
- :mod:`gcs.console.controls`: hold / resume / land / return / abort, checked and sent
  through the operator's path (:mod:`gcs.operator_commands`);
- :mod:`gcs.console.server`: the ASGI app (starlette) served by uvicorn on its own thread;
- ``static/``: the page (plain JS, canvas), shipped in the package.

See docs/console.md.
"""
