"""Control requests: refused with a clear reason before anything is sent, or checked."""

from __future__ import annotations

import json

import pytest

from gcs.console.controls import ControlRequest, Refusal, TokenAuth, check_request

AUTH = TokenAuth("s3cret-token-0123456789")
GOOD = {"authorization": f"Bearer {AUTH.token}", "content-type": "application/json"}


def body(**kw: object) -> bytes:
    return json.dumps({"action": "hold", "uav": None, "confirm": True, **kw}).encode()


def test_a_good_request_is_checked() -> None:
    req = check_request(AUTH, GOOD, body(uav=3))
    assert req == ControlRequest(action="hold", uav=3, confirm=True)


@pytest.mark.parametrize(("headers", "status", "says"), [
    ({"content-type": "application/json"}, 401, "operator's token"),
    ({**GOOD, "authorization": "Basic abc"}, 401, "Bearer"),
    ({**GOOD, "authorization": "Bearer nope"}, 403, "wrong operator token"),
    ({**GOOD, "authorization": "Bearer "}, 401, "Bearer"),
    ({**GOOD, "content-type": "text/plain"}, 415, "JSON"),
])
def test_credentials_and_type_are_checked_first(headers: dict[str, str], status: int,
                                                 says: str) -> None:
    r = check_request(AUTH, headers, b"not even json")
    assert isinstance(r, Refusal)
    assert r.status == status and says in r.error


@pytest.mark.parametrize(("raw", "status", "says"), [
    (b"{", 400, "not JSON"),
    (b"[1, 2]", 422, "body"),
    (body(action="explode"), 422, "action"),
    (body(uav=256), 422, "uav"),
    (body(uav=-1), 422, "uav"),
    (body(uav="3"), 422, "uav"),
    (body(uav=2.5), 422, "uav"),
    (body(confirm=False), 422, "confirm"),
    (json.dumps({"action": "land"}).encode(), 422, "confirm"),
    (body(altitude_m=30), 422, "altitude_m"),
    (b" " * 2000, 413, "longer than"),
])
def test_malformed_requests_name_what_is_wrong(raw: bytes, status: int, says: str) -> None:
    r = check_request(AUTH, GOOD, raw)
    assert isinstance(r, Refusal), r
    assert r.status == status and says in r.error, r


def test_a_console_without_controls_refuses_even_a_good_request() -> None:
    r = check_request(None, GOOD, body())
    assert isinstance(r, Refusal) and r.status == 409


def test_tokens_are_drawn_fresh() -> None:
    assert TokenAuth().token != TokenAuth().token
    assert len(TokenAuth().token) >= 24
