"""``--web HOST:PORT`` and the operator session's network settings."""

from __future__ import annotations

import pytest

from gcs.console.launch import operator_zenoh
from gcs.console.settings import ConsoleSettings, is_loopback, parse_address
from infoswarm.errors import SettingsError
from protocol.zenoh_settings import ZenohMode, ZenohSettings


@pytest.mark.parametrize(("text", "want"), [
    ("127.0.0.1:8470", ("127.0.0.1", 8470)),
    (":0", ("127.0.0.1", 0)),
    ("0.0.0.0:80", ("0.0.0.0", 80)),
    ("[::1]:9000", ("::1", 9000)),
])
def test_addresses(text: str, want: tuple[str, int]) -> None:
    assert parse_address(text) == want


@pytest.mark.parametrize(("text", "says"), [
    ("8470", "HOST:PORT"), ("host:http", "0..65535"), ("host:70000", "0..65535"),
])
def test_a_bad_address_names_the_flag(text: str, says: str) -> None:
    with pytest.raises(SettingsError, match=says) as err:
        parse_address(text)
    assert err.value.problems[0].field == "--web"


def test_loopback_is_this_machine_only() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.10")
    assert ConsoleSettings().loopback and ConsoleSettings().host == "127.0.0.1"


def test_the_operator_session_joins_the_ground_service_network() -> None:
    client = ZenohSettings(mode=ZenohMode.CLIENT, connect=("tcp/10.0.0.1:7447",))
    assert operator_zenoh(client) == client
    peer = ZenohSettings(mode=ZenohMode.PEER, listen=("tcp/0.0.0.0:7447",))
    op = operator_zenoh(peer)
    assert op.mode is ZenohMode.CLIENT and op.connect == ("tcp/127.0.0.1:7447",)
    assert op.listen == ()  # the ground service holds that port
