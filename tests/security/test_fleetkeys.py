"""``infoswarm keys`` and what it writes: a fleet's CA, identities, MAVLink keys, the ACL."""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from gcs.demo import DemoSettings, DemoStack
from infoswarm.cli import main
from infoswarm.fleetkeys import (
    Fleet,
    FleetKeysError,
    add_router,
    check_identity,
    init,
    read_mavlink_key,
    revoke,
    router_identity,
)
from protocol.security import acl, grants


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_init_writes_every_identity_private_files_0600_and_prints_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "fleet"
    assert main(["keys", "init", "--fleet", str(root), "--uavs", "0-2,7",
                 "--router-host", "192.168.1.10"]) == 0
    out = capsys.readouterr().out
    fleet = Fleet(root)
    names = ["router", "gcs", "operator", "sim", "tracker", "uav-0", "uav-1", "uav-2", "uav-7"]
    assert fleet.identities() == tuple(names)
    for name in names:
        ident = fleet.identity(name)
        assert _mode(ident.key) == 0o600 and f"wrote {ident.key} (600)" in out
        assert f"wrote {ident.cert}" in out
    assert _mode(fleet.ca_key) == 0o600
    for u in (0, 1, 2, 7):
        path = fleet.mavlink_key_path(u)
        assert _mode(path) == 0o600 and f"wrote {path} (600)" in out
        assert len(read_mavlink_key(path)) == 32
    keys = {read_mavlink_key(fleet.mavlink_key_path(u)) for u in (0, 1, 2, 7)}
    assert len(keys) == 4  # one key per UAV
    # the router's certificate: CN, DNS and the addresses the clients dial; both usages
    ca = x509.load_pem_x509_certificate(fleet.ca_cert.read_bytes())
    cert = x509.load_pem_x509_certificate(fleet.identity("router").cert.read_bytes())
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "router"
    assert cert.issuer == ca.subject
    cert.verify_directly_issued_by(ca)
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(san.get_values_for_type(x509.DNSName)) == {"router", "localhost"}
    assert set(san.get_values_for_type(x509.IPAddress)) == {
        ipaddress.ip_address("127.0.0.1"), ipaddress.ip_address("192.168.1.10")}
    eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH} <= set(eku)
    left = cert.not_valid_after_utc - dt.datetime.now(dt.UTC)
    assert dt.timedelta(days=364) < left <= dt.timedelta(days=365)


def test_nothing_is_overwritten_without_force(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "fleet"
    init(root, [1])
    key = Fleet(root).mavlink_key_path(1).read_text()
    assert main(["keys", "init", "--fleet", str(root), "--uavs", "1"]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert main(["keys", "add", "--fleet", str(root), "--uav", "1"]) == 2
    assert Fleet(root).mavlink_key_path(1).read_text() == key
    assert main(["keys", "add", "--fleet", str(root), "--uav", "1", "--force"]) == 0
    assert Fleet(root).mavlink_key_path(1).read_text() != key


def test_revoking_a_lost_uav_takes_it_out_of_the_acl_and_deletes_its_keys(
        tmp_path: Path) -> None:
    fleet, _ = init(tmp_path / "fleet", [3, 4])
    gone = revoke(fleet, "uav-3")
    assert fleet.mavlink_key_path(3) in gone and fleet.identity("uav-3").key in gone
    assert not fleet.identity("uav-3").cert.exists()
    assert "uav-3" not in fleet.identities() and fleet.manifest().revoked == ("uav-3",)
    block = acl(fleet.identities())
    assert "uav-3" not in {s["id"] for s in block["subjects"]}
    assert {"cert_common_names": ["uav-4"], "id": "uav-4"} in block["subjects"]
    with pytest.raises(FleetKeysError, match="not an identity"):
        revoke(fleet, "uav-3")


def test_each_uav_may_put_only_on_its_own_keys() -> None:
    puts = {g.keys for g in grants("uav-3") if g.flow == "ingress" and "put" in g.messages}
    keys = {k for ks in puts for k in ks}
    assert keys == {"swarm/*/uav/3/state", "swarm/*/uav/3/status", "swarm/*/uav/3/detection",
                    "swarm/*/uav/3/beacon", "swarm/*/ack/3"}
    op = {k for g in grants("operator") if g.flow == "ingress" and "put" in g.messages
          for k in g.keys}
    assert op == {"swarm/*/cmd/*"}
    sim = {k for g in grants("sim") if g.flow == "ingress" and "put" in g.messages
           for k in g.keys}
    assert sim == {"swarm/*/sim/**"}
    sim_reads = {k for g in grants("sim") if "declare_subscriber" in g.messages
                 and g.flow == "ingress" for k in g.keys}
    assert sim_reads == {"swarm/*/sim/truth"}  # its sensors read the truth, nothing else


def test_the_demo_hands_every_process_its_keys_unless_insecure(tmp_path: Path) -> None:
    secure = DemoStack(DemoSettings(uavs=2), tmp_path / "s")
    assert secure.router_endpoint.startswith("tls/") and secure.fleet is not None
    argv = secure.companion_argv(1)
    assert f'zenoh.config_file="{secure.fleet.zenoh_config("uav-1")}"' in argv
    assert f'mavlink.signing_key_file="{secure.fleet.fleet.mavlink_key_path(1)}"' in argv
    assert secure.client_settings("sim").config_file == secure.fleet.zenoh_config("sim")
    assert "--zenoh-config" in secure.operator_args()
    router = json.loads(secure.fleet.zenoh_config("router").read_text().split("\n", 1)[1])
    assert router["access_control"]["default_permission"] == "deny"
    assert router["listen"]["endpoints"] == [secure.router_endpoint]
    plain = DemoStack(DemoSettings(uavs=2, secure=False), tmp_path / "p")
    assert plain.router_endpoint.startswith("tcp/") and plain.fleet is None
    assert not any("config_file" in a or "signing" in a for a in plain.companion_argv(1))
    assert not (tmp_path / "p" / "fleet").exists()


def test_linked_routers_have_identities_and_only_they_are_granted_the_links(
        tmp_path: Path) -> None:
    one, _ = init(tmp_path / "one", [3])
    assert "router" not in {s["id"] for s in acl(one.identities())["subjects"]}  # no link
    fleet, _ = init(tmp_path / "two", [3], routers=2, router_hosts=("10.0.0.2",))
    assert {"router", "router-1"} <= set(fleet.identities())
    cert = x509.load_pem_x509_certificate(fleet.identity("router-1").cert.read_bytes())
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "router-1"
    alt = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert ipaddress.ip_address("10.0.0.2") in alt.get_values_for_type(x509.IPAddress)
    block = acl(fleet.identities())
    assert {"id": "router-1", "cert_common_names": ["router-1"]} in block["subjects"]
    linked = [r for r in block["rules"] if r["id"].startswith("router")]
    assert {r["flows"][0] for r in linked} == {"ingress", "egress"}
    assert all(r["key_exprs"] == ["swarm/**"] and len(r["messages"]) == 9 for r in linked)
    # a UAV's rights did not grow with the link
    assert not any(r["key_exprs"] == ["swarm/**"] and "put" in r["messages"]
                   for r in block["rules"] if r["id"].startswith("uav-"))
    add_router(fleet, 2, hosts=("10.0.0.3",))
    assert "router-2" in fleet.identities()
    with pytest.raises(FleetKeysError, match=r"router-<1\.\.99>"):
        check_identity("router-0")
    assert [router_identity(k) for k in range(3)] == ["router", "router-1", "router-2"]


def test_a_secured_demo_hosts_companions_with_their_own_keys_over_linked_routers(
        tmp_path: Path) -> None:
    stack = DemoStack(DemoSettings(uavs=12, routers=2), tmp_path / "d")
    assert stack.fleet is not None and len(stack.companion_groups) == 2  # a host per router
    argv = stack.host_argv(stack.companion_groups[1])
    assert argv[argv.index("--fleet") + 1] == str(stack.fleet.fleet.root)
    assert f'zenoh.connect=["{stack.router_endpoints[1]}"]' in argv
    assert not any("config_file" in a for a in argv)  # each companion's, from --fleet
    linked = json.loads(stack.fleet.zenoh_config("router-1").read_text())
    assert linked["connect"]["endpoints"] == [stack.router_endpoints[0]]
    assert linked["listen"]["endpoints"] == [stack.router_endpoints[1]]
    assert linked["transport"]["link"]["tls"]["connect_certificate"].endswith(
        "router-1/cert.pem")
    # what the host makes of that command line: each companion its own identity and key
    from companion.host_cli import host_settings
    from infoswarm.cli import build_parser

    args = build_parser().parse_args(argv[3:])
    settings = host_settings(args)
    assert [s.uav_id for s in settings] == stack.companion_groups[1]
    for s in settings:
        assert s.zenoh.config_file == stack.fleet.zenoh_config(f"uav-{s.uav_id}")
        assert s.mavlink.signing_key_file == stack.fleet.fleet.mavlink_key_path(s.uav_id)
        assert s.zenoh.connect == (stack.router_endpoints[1],)


def test_keys_add_router_writes_a_linked_routers_identity_and_config(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "fleet"
    assert main(["keys", "init", "--fleet", str(root), "--uavs", "0-1"]) == 0
    assert main(["keys", "zenoh", "--fleet", str(root), "--listen", "tls/0.0.0.0:7447",
                 "--connect", "tls/10.0.0.1:7447"]) == 0
    assert not (root / "zenoh" / "router-1.json5").exists()
    assert main(["keys", "add", "--fleet", str(root), "--router", "1",
                 "--router-host", "10.0.0.2"]) == 0
    out = capsys.readouterr().out
    fleet = Fleet(root)
    assert f"wrote {fleet.identity('router-1').key} (600)" in out
    cfg = json.loads((root / "zenoh" / "router-1.json5").read_text().split("\n", 1)[1])
    assert cfg["mode"] == "router" and cfg["connect"]["endpoints"] == ["tls/10.0.0.1:7447"]
    assert cfg["transport"]["link"]["tls"]["listen_certificate"].endswith("router-1/cert.pem")
    # both routers' ACLs now grant the link, the first's too
    first = json.loads((root / "zenoh" / "router.json5").read_text().split("\n", 1)[1])
    for c in (first, cfg):
        ids = {s["id"] for s in c["access_control"]["subjects"]}
        assert {"router", "router-1"} <= ids
