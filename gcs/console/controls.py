"""The console's controls: a request checked, then sent on the operator's path.

A control request is ``POST /api/command`` with a JSON body :class:`ControlRequest`
(``{"action": "hold", "uav": null, "confirm": true}``) and the operator's credentials.
:func:`check_request` turns raw bytes into a request or a :class:`Refusal` (HTTP status
and a message naming what is wrong); only a checked request reaches the
:class:`Controller`, which sends it with :class:`gcs.operator_commands.OperatorLink`:
the command ``infoswarm hold`` sends, as sender ``operator``, re-sent until every UAV
answered. Each command's result per UAV is kept in a :class:`CommandBook` that the
frames carry to every page.

Credentials: an :class:`Authenticator`. Until the fleet has an operator identity (issue:
TLS/ACLs), :class:`TokenAuth` checks a bearer token drawn at start and printed by
``infoswarm launch|demo --web``; another authenticator (e.g. one that checks a client
certificate's fleet identity) plugs in by the same protocol.
"""

from __future__ import annotations

import hmac
import json
import secrets
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from protocol.messages import Ack, CommandKind

ACTIONS: dict[str, CommandKind] = {
    "hold": CommandKind.HOLD,
    "resume": CommandKind.START_FORMATION,  # the ground service hears it as "resume"
    "land": CommandKind.LAND,
    "return": CommandKind.RETURN,
    "abort": CommandKind.ABORT,
}
MAX_BODY = 1024  # bytes: a control request is ~50


class ControlRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    action: Literal["hold", "resume", "land", "return", "abort"]
    uav: int | None = Field(default=None, ge=0, le=255, description="None: every UAV")
    confirm: Literal[True] = Field(
        description="the operator confirmed (the page asks first); required"
    )


@dataclass(frozen=True)
class Refusal:
    status: int
    error: str


class Authenticator(Protocol):
    @property
    def scheme(self) -> str:
        """What the operator presents, e.g. "token"."""

    def check(self, headers: Mapping[str, str]) -> Refusal | None:
        """None if the request carries the operator's credentials, else why not."""


@dataclass(frozen=True)
class TokenAuth:
    """A bearer token (``Authorization: Bearer <token>``), compared in constant time."""

    token: str = field(default_factory=lambda: secrets.token_urlsafe(24))
    scheme: str = "token"

    def matches(self, given: str) -> bool:
        return hmac.compare_digest(given.encode(), self.token.encode())

    def check(self, headers: Mapping[str, str]) -> Refusal | None:
        auth = headers.get("authorization")
        if not auth:
            return Refusal(401, "control needs the operator's token: "
                           "'Authorization: Bearer <token>' (printed when the console started)")
        kind, _, given = auth.partition(" ")
        if kind.lower() != "bearer" or not given:
            return Refusal(401, "the Authorization header must be 'Bearer <token>'")
        if not self.matches(given.strip()):
            return Refusal(403, "wrong operator token")
        return None


def check_request(auth: Authenticator | None, headers: Mapping[str, str], body: bytes
                  ) -> ControlRequest | Refusal:
    """Credentials first (an unauthenticated request learns nothing more), then the body."""
    if auth is None:
        return Refusal(409, "this console has no controls (a replay, or started read-only)")
    refused = auth.check(headers)
    if refused is not None:
        return refused
    ctype = headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/json":
        return Refusal(415, "the body must be JSON (Content-Type: application/json)")
    if len(body) > MAX_BODY:
        return Refusal(413, f"the body is longer than {MAX_BODY} bytes")
    try:
        raw = json.loads(body)
    except (ValueError, UnicodeDecodeError) as exc:
        return Refusal(400, f"the body is not JSON: {exc}")
    try:
        return ControlRequest.model_validate(raw)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(x) for x in e['loc']) or 'body'}: {e['msg']}" for e in exc.errors()
        )
        return Refusal(422, f"malformed control request: {problems}")


@dataclass
class CommandRecord:
    seq: int
    action: str
    uav: int | None
    t: float
    command_id: str | None = None
    expected: list[int] = field(default_factory=list)
    results: dict[int, tuple[str, str]] = field(default_factory=dict)  # uid: (result, reason)
    done: bool = False
    error: str | None = None

    def view(self) -> dict[str, Any]:
        return {
            "seq": self.seq, "action": self.action, "uav": self.uav, "t": round(self.t, 2),
            "id": self.command_id, "expected": self.expected, "done": self.done,
            "error": self.error,
            "results": {str(u): {"result": r, "reason": why}
                        for u, (r, why) in sorted(self.results.items())},
        }


class CommandBook:
    """The console's latest commands and their results per UAV; thread-safe."""

    def __init__(self, keep: int = 20) -> None:
        self._lock = threading.Lock()
        self._records: deque[CommandRecord] = deque(maxlen=keep)
        self._seq = 0
        self.version = 0

    def new(self, action: str, uav: int | None, t: float) -> CommandRecord:
        with self._lock:
            self._seq += 1
            rec = CommandRecord(self._seq, action, uav, t)
            self._records.append(rec)
            self.version += 1
            return rec

    def update(self, rec: CommandRecord, change: Callable[[CommandRecord], None]) -> None:
        with self._lock:
            change(rec)
            self.version += 1

    def view(self) -> list[dict[str, Any]]:
        with self._lock:
            return [r.view() for r in self._records]


class Sender(Protocol):
    """What the controller sends through (:class:`gcs.operator_commands.OperatorLink`)."""

    def send(self, kind: CommandKind, uav_id: int | None, wait_s: float,
             on_ack: Callable[[Ack], None] | None = None,
             on_sent: Callable[[Any], None] | None = None) -> Any: ...


class Controller:
    """Runs checked requests on a worker thread (never the mission loop, never the page's
    event loop), one at a time and in order."""

    def __init__(self, sender: Sender, wait_s: float, book: CommandBook | None = None,
                 clock: Callable[[], float] = time.time) -> None:
        self.sender = sender
        self.wait_s = wait_s
        self.book = book or CommandBook()
        self.clock = clock
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="console-cmd")

    def submit(self, req: ControlRequest) -> CommandRecord:
        rec = self.book.new(req.action, req.uav, self.clock())
        self._pool.submit(self._run, req, rec)
        return rec

    def _run(self, req: ControlRequest, rec: CommandRecord) -> None:
        book = self.book

        def sent(out: Any) -> None:
            def change(r: CommandRecord) -> None:
                r.command_id = out.command.command_id
                r.expected = sorted(out.expected)
            book.update(rec, change)

        def acked(ack: Ack) -> None:
            def change(r: CommandRecord) -> None:
                r.results[ack.uav_id] = (ack.result.value, ack.reason)
            book.update(rec, change)

        try:
            out = self.sender.send(ACTIONS[req.action], req.uav, self.wait_s,
                                   on_ack=acked, on_sent=sent)
        except Exception as exc:  # the page must hear of any failure, the worker survives
            why = f"not sent: {exc}"
            book.update(rec, lambda r: setattr(r, "error", why))
            return

        def finish(r: CommandRecord) -> None:
            r.done = True
            for u in out.expected:
                r.results.setdefault(u, ("no answer", f"within {self.wait_s:.0f} s"))
            if not out.expected:
                r.error = "no UAV is online in this mission"
        book.update(rec, finish)

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
