"""Starting the console from the commands: ``--web HOST:PORT`` of launch, demo and report."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console

from gcs.console.settings import ConsoleSettings, parse_address
from protocol.transport import Transport
from protocol.zenoh_settings import ZenohMode, ZenohSettings

WEB_HELP = ("serve the operator's web console on HOST:PORT (e.g. 127.0.0.1:8470; "
            "docs/console.md)")


def console_settings(web: str, **changes: object) -> ConsoleSettings:
    host, port = parse_address(web)
    return ConsoleSettings.model_validate({"host": host, "port": port, **changes})


def operator_zenoh(z: ZenohSettings, config_file: Path | None = None) -> ZenohSettings:
    """How the console's operator session joins the network the ground service is on:
    the same client settings, or a client of the ground service's own listen endpoints.
    ``config_file``: the operator's own Zenoh config (its TLS identity, where the fleet has
    one: ``<fleet>/zenoh/operator.json5``); else the ground service's carries over."""
    if config_file is not None:
        z = z.model_copy(update={"config_file": config_file})
    if z.mode is ZenohMode.CLIENT or not z.listen:
        return z
    connect = tuple(e.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]")
                    for e in z.listen)
    return z.model_copy(update={"mode": ZenohMode.CLIENT, "connect": connect, "listen": ()})


@contextmanager
def live_console(web: str | None, open_operator: Callable[[], Transport],
                 console: Console) -> Iterator[Callable[..., None] | None]:
    """The console while the mission runs; yields the mission loop's observer (or None)."""
    if web is None:
        yield None
        return
    from gcs.console.live import LiveConsole

    settings = console_settings(web)
    transport = open_operator()
    try:
        with LiveConsole(settings, transport) as live:
            console.print(f"operator console: {live.login_url()}", soft_wrap=True)
            console.print("  (the address carries the control token; view only: "
                          f"{live.url})", soft_wrap=True)
            yield live.observe
    finally:
        transport.close()


def serve_replay(log: Path, web: str, console: Console,
                 stop: threading.Event | None = None) -> None:
    """``infoswarm report LOG --web``: the log in the console until Ctrl-C (or ``stop``)."""
    from gcs.console.controls import TokenAuth
    from gcs.console.replay import MissionReplay
    from gcs.console.server import ConsoleServer

    settings = console_settings(web)
    replay = MissionReplay(log, settings)
    auth = None if settings.loopback else TokenAuth()  # off loopback, viewing needs it
    server = ConsoleServer(settings, replay, auth=auth)
    server.start()
    done = stop or threading.Event()
    old = None
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, lambda *_: done.set()) for s in (signal.SIGINT,
                                                                    signal.SIGTERM)}
    try:
        url = server.url + ("" if auth is None else f"#token={auth.token}")
        console.print(f"replay console: {url}  ({replay.t_last - replay.t_first:.0f} s "
                      f"of mission, Ctrl-C to stop)", soft_wrap=True)
        done.wait()
    finally:
        server.stop()
        if old is not None:
            for s, h in old.items():
                signal.signal(s, h)
