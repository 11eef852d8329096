"""The console's web server: a starlette app, served by uvicorn on a thread of its own.

Routes::

    GET  /              the page (static/index.html)
    GET  /static/...    its script and style, from the package (no CDN, no internet)
    GET  /api/info      {"mode", "mission", "controls", "view_needs_token"}
    WS   /ws            frames, pushed at push_hz (live) or on {"seek": t} (replay)
    POST /api/command   a control request (gcs.console.controls), the operator's token

The server's event loop runs on its own thread; the mission loop only ever puts a value
into a :class:`~gcs.console.channel.LatestValue`. A pump task on the event loop takes the
newest value at the push rate (only while a browser is connected), builds the frame once
and gives it to each browser's one-frame slot: a browser that has not taken the last frame
when the next is ready loses it (counted), it never queues.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable, MutableMapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol
from urllib.parse import urlsplit

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from gcs.console.controls import (
    Authenticator,
    CommandBook,
    Controller,
    ControlRequest,
    Refusal,
    check_request,
)
from gcs.console.settings import ConsoleSettings
from gcs.console.view import build_frame
from infoswarm.errors import InfoswarmError

if TYPE_CHECKING:
    import uvicorn

    from gcs.console.live import LiveFeed

log = logging.getLogger(__name__)

STATIC = __import__("importlib.resources", fromlist=["files"]).files("gcs.console") / "static"

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

FIGURES_EVERY_S = 0.5  # the achieved log det F, Gamma, SINR: a readout, 2 Hz is plenty

CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
       "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'")


@dataclass(eq=False)
class Client:
    """One browser: a slot for one frame and how many it lost."""

    slot: str | None = None
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    sent: int = 0
    dropped: int = 0

    def give(self, text: str) -> None:
        if self.slot is not None:
            self.dropped += 1
        self.slot = text
        self.ready.set()


class Source(Protocol):
    mode: str
    mission: str

    def hello(self) -> list[dict[str, Any]]:
        """Messages for a browser that just connected."""

    def next_frame(self) -> str | None:
        """Live: the next frame's text if there is a new one (the pump calls this)."""

    def seek(self, t: float) -> dict[str, Any]:
        """Replay: the frame at ``t`` (with trails)."""

    def set_clients(self, n: int) -> None: ...


class TrailBook:
    """The last ``n`` positions of each UAV, from the frames pushed."""

    def __init__(self, n: int) -> None:
        self.n = max(1, n)
        self.trails: dict[int, deque[list[float | None]]] = {}

    def add(self, frame: dict[str, Any]) -> None:
        for u in frame["uavs"]:
            if u["p"] is not None:
                trail = self.trails.get(u["id"])
                if trail is None:
                    trail = self.trails[u["id"]] = deque(maxlen=self.n)
                trail.append(u["p"])

    def view(self) -> dict[str, list[list[float | None]]]:
        return {str(u): list(t) for u, t in self.trails.items()}


class LiveSource:
    mode = "live"

    def __init__(self, feed: LiveFeed, book: CommandBook, settings: ConsoleSettings) -> None:
        self.feed = feed
        self.book = book
        self.mission = ""
        self.trails = TrailBook(int(settings.trail_s * settings.push_hz))
        self.last: dict[str, Any] | None = None
        self.built = 0
        self.build_s = 0.0
        self._figures_at = -math.inf

    def set_clients(self, n: int) -> None:
        self.feed.clients = n

    def next_frame(self) -> str | None:
        inp = self.feed.channel.take()
        if inp is None:
            return None
        t0 = time.perf_counter()
        self.mission = inp.mission
        figures = inp.now - self._figures_at >= FIGURES_EVERY_S or self.last is None
        frame = build_frame(inp, figures=figures)
        if figures:
            self._figures_at = inp.now
        else:  # between evaluations, the last ones of the same plan
            last = None if self.last is None else self.last["plan"]
            if frame["plan"] is not None and last and last["id"] == frame["plan"]["id"]:
                frame["plan"]["achieved"] = last["achieved"]
        frame["type"] = "frame"
        frame["commands"] = self.book.view()
        self.trails.add(frame)
        self.last = frame
        text = json.dumps(frame, separators=(",", ":"))
        self.built += 1
        self.build_s += time.perf_counter() - t0
        return text

    def hello(self) -> list[dict[str, Any]]:
        msgs: list[dict[str, Any]] = [{"type": "trails", "trails": self.trails.view()}]
        if self.last is not None:
            msgs.append(self.last)
        return msgs

    def seek(self, t: float) -> dict[str, Any]:
        raise InfoswarmError("a live console does not seek")


def _same_origin(headers: Any) -> bool:
    """A browser's request from a page of this server (or not from a browser at all)."""
    origin = headers.get("origin")
    if not origin:
        return True
    return bool(urlsplit(origin).netloc == headers.get("host", ""))


def _refuse(r: Refusal) -> JSONResponse:
    return JSONResponse({"error": r.error}, status_code=r.status)


class SecurityHeaders:
    """Every HTTP response: no framing, no sniffing, scripts from this server only."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                headers += [
                    (b"content-security-policy", CSP.encode()),
                    (b"x-content-type-options", b"nosniff"),
                    (b"referrer-policy", b"no-referrer"),
                    (b"cache-control", b"no-store"),
                ]
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, with_headers)


class ConsoleApp:
    """The routes, the browsers connected, the pump."""

    def __init__(self, settings: ConsoleSettings, source: Source,
                 auth: Authenticator | None, controller: Controller | None) -> None:
        self.settings = settings
        self.source = source
        self.auth = auth
        self.controller = controller if auth is not None else None
        self.clients: set[Client] = set()
        self.refused = 0  # control requests refused (any reason)
        self.app = Starlette(
            routes=[
                Route("/", self.index),
                Route("/api/info", self.info),
                Route("/api/command", self.command, methods=["POST"]),
                Route("/favicon.ico", self.favicon),
                WebSocketRoute("/ws", self.ws),
                Mount("/static", StaticFiles(directory=str(STATIC)), name="static"),
            ],
            lifespan=self.lifespan,
        )
        self.asgi = SecurityHeaders(self.app)

    @property
    def view_needs_token(self) -> bool:
        need = self.settings.view_needs_token
        return not self.settings.loopback if need is None else need

    @contextlib.asynccontextmanager
    async def lifespan(self, app: Starlette) -> AsyncIterator[None]:
        pump = asyncio.create_task(self.pump()) if self.source.mode == "live" else None
        try:
            yield
        finally:
            if pump is not None:
                pump.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await pump

    async def pump(self) -> None:
        period = 1.0 / self.settings.push_hz
        while True:
            await asyncio.sleep(period / 2)  # the feed decides the rate; sample twice as often
            if not self.clients:
                continue
            try:
                text = self.source.next_frame()
            except Exception:  # a bad frame must not end the console
                log.exception("building a console frame failed")
                continue
            if text is not None:
                for c in self.clients:
                    c.give(text)

    async def index(self, request: Request) -> Response:
        return FileResponse(str(STATIC / "index.html"), media_type="text/html")

    async def favicon(self, request: Request) -> Response:
        return Response(status_code=204)

    async def info(self, request: Request) -> Response:
        return JSONResponse({
            "mode": self.source.mode, "mission": self.source.mission,
            "controls": self.controller is not None,
            "view_needs_token": self.view_needs_token,
            "auth": None if self.auth is None else self.auth.scheme,
            "refused": self.refused,
        })

    async def command(self, request: Request) -> Response:
        if not _same_origin(request.headers):
            self.refused += 1
            return _refuse(Refusal(403, "cross-origin control request"))
        body = await request.body()
        checked = check_request(self.auth if self.controller is not None else None,
                                request.headers, body)
        if isinstance(checked, Refusal):
            self.refused += 1
            log.warning("console: control request refused (%d): %s", checked.status,
                        checked.error)
            return _refuse(checked)
        assert isinstance(checked, ControlRequest) and self.controller is not None
        rec = self.controller.submit(checked)
        log.info("console: operator %s to %s", checked.action,
                 "all" if checked.uav is None else f"UAV {checked.uav}")
        return JSONResponse({"seq": rec.seq, "action": rec.action, "uav": rec.uav},
                            status_code=202)

    async def ws(self, ws: WebSocket) -> None:
        if not _same_origin(ws.headers):
            await ws.close(code=1008, reason="cross-origin")
            return
        if self.view_needs_token:
            token = ws.query_params.get("token", "")
            refused = None if self.auth is None else self.auth.check(
                {"authorization": f"Bearer {token}"})
            if self.auth is None or refused is not None:
                await ws.close(code=1008, reason="this console needs the operator's token")
                return
        if len(self.clients) >= self.settings.max_clients:
            await ws.close(code=1013, reason="too many browsers")
            return
        await ws.accept()
        try:
            for msg in self.source.hello():  # in full, before any frame is dropped
                await ws.send_text(json.dumps(msg, separators=(",", ":")))
        except WebSocketDisconnect:
            return
        client = Client()
        self.clients.add(client)
        self.source.set_clients(len(self.clients))
        sender = asyncio.create_task(self._send(ws, client))
        try:
            while True:
                raw = await ws.receive_text()
                self._on_message(client, raw)
        except WebSocketDisconnect:
            pass
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender
            self.clients.discard(client)
            self.source.set_clients(len(self.clients))

    def _on_message(self, client: Client, raw: str) -> None:
        if self.source.mode != "replay" or len(raw) > 256:
            return
        try:
            t = float(json.loads(raw)["seek"])
        except (ValueError, KeyError, TypeError):
            return
        frame = self.source.seek(t)
        client.give(json.dumps(frame, separators=(",", ":")))

    async def _send(self, ws: WebSocket, client: Client) -> None:
        while True:
            await client.ready.wait()
            client.ready.clear()
            text, client.slot = client.slot, None
            if text is not None:
                await ws.send_text(text)
                client.sent += 1


class ConsoleServer:
    """The app on uvicorn, on its own thread and event loop."""

    def __init__(self, settings: ConsoleSettings, source: Source,
                 auth: Authenticator | None = None, controller: Controller | None = None
                 ) -> None:
        self.settings = settings
        self.console = ConsoleApp(settings, source, auth, controller)
        self._server: uvicorn.Server | None = None
        self._thread: threading.Thread | None = None
        self.port = settings.port

    @property
    def url(self) -> str:
        host = self.settings.host
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/"

    def start(self, timeout_s: float = 15.0) -> None:
        import uvicorn

        config = uvicorn.Config(
            self.console.asgi, host=self.settings.host, port=self.settings.port,
            log_level="warning", ws="websockets-sansio", lifespan="on", access_log=False,
            ws_max_size=4096, ws_ping_interval=5.0, ws_ping_timeout=10.0,
        )
        server = uvicorn.Server(config)
        self._server = server
        self._thread = threading.Thread(target=server.run, name="console-web", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not server.started:
            if not self._thread.is_alive():
                raise InfoswarmError(f"the console could not listen on "
                                     f"{self.settings.host}:{self.settings.port}")
            if time.monotonic() > deadline:
                self.stop()
                raise InfoswarmError("the console's server did not start in time")
            time.sleep(0.01)
        sockets = [s for srv in server.servers for s in (srv.sockets or ())]
        if sockets:
            self.port = int(sockets[0].getsockname()[1])

    def stop(self, timeout_s: float = 5.0) -> None:
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._server = None
        self._thread = None
