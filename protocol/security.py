"""Zenoh, closed: mutual TLS with the fleet CA and an access-control list made from the fleet.

Every process opens its session from a Zenoh config file written here
(:func:`write_zenoh_configs`, run by ``infoswarm keys``): its own certificate and key, the
fleet CA as the only root, ``enable_mtls`` (the router asks every client for a certificate
of the fleet) and ``verify_name_on_connect`` (a client checks the router's certificate
names the address it dialled). The router's config adds the access-control list
(:func:`acl`): default deny, subjects matched by certificate common name, one policy per
identity. So the key a message arrives on is bound to an authenticated identity, and the
receive rules' sender check (:func:`protocol.keys.sender_allowed`) stands on it.

What zenoh-python 1.10.2 does, as measured on loopback (docs/security.md, "Measured"):

- A put is checked ``ingress`` on the publisher's link and ``egress`` on each subscriber's.
  A client's declared publisher sends only once the router has passed it a matching
  subscriber's declaration, so a writer needs ``declare_subscriber`` *egress* too;
  a subscriber needs ``declare_subscriber`` (ingress) as well, and a subscription wider
  than every rule that allows it (``swarm/m/**`` against a rule on ``swarm/m/uav/*/state``)
  is dropped whole, silently: it receives nothing, not even the allowed part. So each rule
  below names exactly the key expressions the project subscribes to (or wider ones).
- Liveliness: ``liveliness_token`` ingress for the declarer, ``declare_liveliness_subscriber``
  and ``liveliness_query`` (history) ingress plus ``liveliness_token`` egress for a watcher.
- The plan's query: ``query`` ingress and ``reply`` egress for the asker; ``declare_queryable``
  and ``reply`` ingress plus ``query`` egress for the ground service.
- The ACL of a session applies to what it receives from remote links (router or peer);
  a session's own local publications are not checked. A peer-to-peer fleet would need the
  ACL in every peer (and each peer's listen certificate naming its address); the fleet
  here uses one router, and the ACL lives there.
- Denials are logged by Zenoh at TRACE (``zenoh::net::routing::interceptor::access_control``:
  ``... CertCommonName(uav-3) ... is unauthorized to Put (ingress) on <key>``); TLS
  refusals at WARN (``zenoh_link_tls``). ``infoswarm router --log-refusals`` shows the
  latter, ``--log-acl`` both (a line per message: tests and investigations only).
- The ACL applies on a router-to-router link as on a client's link (the remote router is
  matched by its certificate's common name): linked routers (``router``, ``router-<k>``)
  pass each other nothing unless their identities are granted the link (:func:`_links`).
- Zenoh 1.10.2's TLS has no certificate revocation list (``transport/link/tls`` has no such
  key): a lost identity is revoked by taking it out of the ACL (``infoswarm keys revoke``;
  it may still complete TLS, and then may do nothing), or by a new CA.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from infoswarm.fleetkeys import (
    Fleet,
    FleetKeysError,
    init,
    is_router,
    router_identity,
    uav_identity,
)

# ---- what each identity may do ----------------------------------------------------------


@dataclass(frozen=True)
class Grant:
    """Messages of some kinds, in one direction, on some key expressions."""

    flow: str  # "ingress": from the identity to the router; "egress": to the identity
    messages: tuple[str, ...]
    keys: tuple[str, ...]


PUT_IN = ("put",)
SUB_IN = ("declare_subscriber",)
LIVE_WATCH_IN = ("declare_liveliness_subscriber", "liveliness_query")


def _writes(keys: Sequence[str], root: str) -> list[Grant]:
    """Put on ``keys``, and hear of the subscribers.

    A declared publisher of a client sends only when the router has told it of a matching
    subscriber (writer-side filtering); that news is a ``declare_subscriber`` *egress*,
    checked against the subscriber's key expression, which is usually wider than the
    writer's key (``uav/*/state`` against ``uav/3/state``). Without it the put is allowed
    and never made (measured). Subscribers' key expressions are no secret: every identity
    hears of all of them under ``<root>/**``.
    """
    return [Grant("ingress", PUT_IN, tuple(keys)),
            Grant("egress", ("declare_subscriber",), (f"{root}/**",))]


def _reads(keys: Sequence[str]) -> list[Grant]:
    """Subscribe to ``keys`` and be sent what is put there."""
    return [Grant("ingress", SUB_IN, tuple(keys)), Grant("egress", PUT_IN, tuple(keys))]


def _watches(keys: Sequence[str]) -> list[Grant]:
    """Watch the liveliness tokens under ``keys`` (with their history)."""
    return [Grant("ingress", LIVE_WATCH_IN, tuple(keys)),
            Grant("egress", ("liveliness_token",), tuple(keys))]


ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query")


def _links(root: str) -> list[Grant]:
    """What crosses a link between two of the fleet's routers: everything under ``root``,
    both ways.

    Zenoh's ACL applies on every unicast transport, a router's as a client's (zenoh 1.x
    ``interceptor/access_control.rs``: ``new_transport_unicast`` matches the remote's
    certificate common name whatever it is), so a default-deny router refuses what its
    linked router forwards unless that router's identity is granted it. What a linked
    router forwards it has already checked against the ACL of the client it came from (each
    router holds the whole fleet's ACL), and the declarations it forwards (its clients'
    subscriptions, the plan's queryable, liveliness tokens and watchers) carry the
    clients' own key expressions, which a narrower rule would drop whole. So a router
    identity is trusted with its clients' traffic: its key is as precious as the router.
    """
    return [Grant(flow, ALL_MESSAGES, (f"{root}/**",)) for flow in ("ingress", "egress")]


def grants(identity: str, root: str = "swarm") -> list[Grant]:
    """What ``identity`` may do, on every mission under ``root`` (``<root>/*/...``).

    The keys are those of :mod:`protocol.keys`; the subscriptions are those of the project's
    code (companion/wire.py, gcs/service.py, gcs/operator_cli.py), each allowed as written.
    """
    p = f"{root}/*"
    if identity.startswith("uav-"):
        n = int(identity[4:])
        return [
            *_writes([f"{p}/uav/{n}/state", f"{p}/uav/{n}/status",
                      f"{p}/uav/{n}/detection", f"{p}/uav/{n}/beacon", f"{p}/ack/{n}"], root),
            Grant("ingress", ("liveliness_token",), (f"{p}/alive/uav/{n}",)),
            *_reads([f"{p}/uav/*/state", f"{p}/uav/*/beacon", f"{p}/target", f"{p}/plan",
                     f"{p}/swarm",
                     f"{p}/cmd/{n}", f"{p}/cmd/all"]),
            *_watches([f"{p}/alive/gcs"]),
            Grant("ingress", ("query",), (f"{p}/plan",)),
            Grant("egress", ("reply", "declare_queryable"), (f"{p}/plan",)),  # a querier
            # sends only to queryables it heard of, as a publisher to subscribers
        ]
    if identity == "gcs":
        return [
            # the swarm picture: the companions keep clear of the UAVs outside their graph
            # with it (companion/neighbours.py); denied, they flew to 1.8 m of each other
            *_writes([f"{p}/plan", f"{p}/target", f"{p}/swarm", f"{p}/cmd/*"], root),
            Grant("ingress", ("liveliness_token",), (f"{p}/alive/gcs",)),
            Grant("ingress", ("declare_queryable", "reply"), (f"{p}/plan",)),
            Grant("egress", ("query",), (f"{p}/plan",)),
            *_reads([f"{p}/uav/*/state", f"{p}/uav/*/status", f"{p}/uav/*/detection",
                     f"{p}/ack/*", f"{p}/cmd/all", f"{p}/sim/truth", f"{p}/track"]),
            *_watches([f"{p}/alive/uav/*"]),
        ]
    if identity == "operator":
        return [
            *_writes([f"{p}/cmd/*"], root),
            *_reads([f"{p}/uav/*/state", f"{p}/uav/*/status", f"{p}/ack/*"]),
            *_watches([f"{p}/alive/**"]),
        ]
    if identity == "sim":  # the target's truth, and the simulated sensors that read it
        return [*_writes([f"{p}/sim/**"], root), *_reads([f"{p}/sim/truth"])]
    if identity == "tracker":
        return _writes([f"{p}/track"], root)
    if is_router(identity):
        # at another router: a link (a router's own session is local, the ACL does not
        # apply to it)
        return _links(root)
    raise ValueError(f"no grants for identity {identity!r}")


def acl(identities: Iterable[str], root: str = "swarm") -> dict[str, Any]:
    """Zenoh's ``access_control`` block: default deny, one subject and policy per identity
    (the routers only when there are several: the links between them)."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    identities = list(identities)
    linked = sum(1 for i in identities if is_router(i)) > 1
    for ident in identities:
        if is_router(ident) and not linked:
            continue
        ids = []
        for k, g in enumerate(grants(ident, root)):
            rule_id = f"{ident}:{k}"
            rules.append({"id": rule_id, "permission": "allow", "flows": [g.flow],
                          "messages": list(g.messages), "key_exprs": list(g.keys)})
            ids.append(rule_id)
        if not ids:
            continue
        subjects.append({"id": ident, "cert_common_names": [ident]})
        policies.append({"id": ident, "rules": ids, "subjects": [ident]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


# ---- Zenoh configs ----------------------------------------------------------------------


def tls_block(fleet: Fleet, identity: str, listen: bool = False) -> dict[str, Any]:
    """``transport/link/tls`` for ``identity``: its certificate, the fleet CA, mutual TLS."""
    ident = fleet.identity(identity)
    block: dict[str, Any] = {
        "root_ca_certificate": str(fleet.ca_cert.resolve()),
        "enable_mtls": True,
        "verify_name_on_connect": True,
        "connect_certificate": str(ident.cert.resolve()),
        "connect_private_key": str(ident.key.resolve()),
    }
    if listen:
        block["listen_certificate"] = str(ident.cert.resolve())
        block["listen_private_key"] = str(ident.key.resolve())
    return block


LEASE_MS = 3000
"""The router's lease (deploy/zenoh-router.json5 says why 3 s)."""


def router_config(fleet: Fleet, listen: Sequence[str], root: str = "swarm",
                  lease_ms: int = LEASE_MS, identities: Sequence[str] | None = None,
                  identity: str = "router", connect: Sequence[str] = (),
                  ) -> dict[str, Any]:
    """A router's config: its TLS identity (``router``, or a linked ``router-<k>`` that
    dials the routers at ``connect``), the lease, and the ACL of ``identities`` (default:
    the fleet's), the same on every router of the fleet."""
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {"tx": {"lease": lease_ms, "keep_alive": 4},
                     "tls": tls_block(fleet, identity, listen=True)},
            "unicast": {"max_sessions": 256},
        },
        "access_control": acl(fleet.identities() if identities is None else identities, root),
    }


def client_config(fleet: Fleet, identity: str, connect: Sequence[str]) -> dict[str, Any]:
    return {
        "mode": "client",
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": tls_block(fleet, identity)}},
    }


def zenoh_config_path(fleet: Fleet, identity: str) -> Path:
    return fleet.root / "zenoh" / f"{identity}.json5"


def write_zenoh_configs(
    fleet: Fleet, router_listen: Sequence[str], connect: Sequence[str], root: str = "swarm",
    install_dir: Path | None = None,
) -> list[Path]:
    """One Zenoh config per identity of the fleet (the router's with the ACL); returns them.

    The key paths in them are where the fleet directory will be installed (``install_dir``,
    e.g. ``/etc/infoswarm/fleet``; default: where it is now). Rewritten every time (they
    hold no secret, only paths): after a revocation or a new UAV, run it again and restart
    the router.

    A linked router's config (``router-<k>``) listens where the first one does, on its own
    machine, and dials the first router where the clients do (``connect``); its own clients
    are pointed at it by their ``connect`` (``--set zenoh.connect=[...]``), and a chain or
    other endpoints are given on ``infoswarm router``'s command line (``--listen``,
    ``--connect``).
    """
    written = []
    at = Fleet(install_dir) if install_dir is not None else fleet
    for ident in fleet.identities():
        if ident == "router":
            cfg = router_config(at, router_listen, root, identities=fleet.identities())
        elif is_router(ident):
            cfg = router_config(at, router_listen, root, identities=fleet.identities(),
                                identity=ident, connect=connect)
        else:
            cfg = client_config(at, ident, connect)
        path = zenoh_config_path(fleet, ident)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = (f"// Zenoh config of {ident}, generated by `infoswarm keys` from "
                  f"{fleet.manifest_path.name}; do not edit (regenerate it).\n")
        path.write_text(header + json.dumps(cfg, indent=2) + "\n")
        written.append(path)
    for stale in (fleet.root / "zenoh").glob("*.json5"):
        if stale not in written:
            stale.unlink()  # a revoked identity's config
    return written


def uav_key_settings(fleet: Fleet, uav_id: int) -> list[str]:
    """The companion settings (``KEY=VALUE``) that make UAV ``uav_id``'s companion speak as
    ``uav-<id>`` on Zenoh (its certificate, in its Zenoh config) and sign MAVLink with its
    own key: what ``infoswarm companion`` is given on an aircraft, and what ``infoswarm
    companions --fleet`` gives each of its companions."""
    config = zenoh_config_path(fleet, uav_identity(uav_id))
    key = fleet.mavlink_key_path(uav_id)
    missing = [str(p) for p in (config, key, fleet.identity(uav_identity(uav_id)).key)
               if not p.is_file()]
    if missing:
        raise FleetKeysError(f"{fleet.root} has no keys for UAV {uav_id}: "
                             f"{', '.join(missing)} missing (infoswarm keys add --uav "
                             f"{uav_id}, then keys zenoh)")
    return [f'zenoh.config_file="{config}"', f'mavlink.signing_key_file="{key}"']


def tls_endpoint(host: str, port: int) -> str:
    return f"tls/{host}:{port}"


@dataclass(frozen=True)
class DemoFleet:
    """A throwaway fleet for one run on this machine (``infoswarm demo``, the e2e tests),
    and the arguments that hand each process its keys."""

    fleet: Fleet
    routers: int = 1

    @classmethod
    def make(cls, root: Path, uav_ids: Iterable[int],
             router_endpoints: str | Sequence[str]) -> DemoFleet:
        """The fleet of the routers at ``router_endpoints`` (one, or several linked in a
        chain: router k dials router k - 1)."""
        endpoints = [router_endpoints] if isinstance(router_endpoints, str) else list(
            router_endpoints)
        fleet, _ = init(root, uav_ids, name="infoswarm demo fleet", routers=len(endpoints),
                        force=True)
        write_zenoh_configs(fleet, endpoints[:1], endpoints[:1])
        for k in range(1, len(endpoints)):  # the chain's own endpoints
            name = router_identity(k)
            path = zenoh_config_path(fleet, name)
            cfg = router_config(fleet, endpoints[k:k + 1], identities=fleet.identities(),
                                identity=name, connect=endpoints[k - 1:k])
            path.write_text(json.dumps(cfg, indent=2) + "\n")
        return cls(fleet, len(endpoints))

    def zenoh_config(self, identity: str) -> Path:
        return zenoh_config_path(self.fleet, identity)

    def zenoh_args(self, identity: str) -> list[str]:
        return ["--set", f'zenoh.config_file="{self.zenoh_config(identity)}"']

    def router_args(self, k: int = 0) -> list[str]:
        """Router ``k``'s (0: the first; k: ``router-<k>``, linked to router k - 1)."""
        return ["--config", str(self.zenoh_config(router_identity(k))), "--log-refusals"]

    def host_args(self) -> list[str]:
        """What ``infoswarm companions`` needs to give each of its companions its own keys."""
        return ["--fleet", str(self.fleet.root)]

    def mock_args(self) -> list[str]:
        return ["--signing-keys", str(self.fleet.root / "mavlink"),
                "--zenoh-config", str(self.zenoh_config("sim"))]

    def companion_args(self, uav_id: int) -> list[str]:
        return [a for o in uav_key_settings(self.fleet, uav_id) for a in ("--set", o)]


__all__ = ["ALL_MESSAGES", "DemoFleet", "acl", "client_config", "grants", "router_config",
           "tls_block", "uav_identity", "uav_key_settings", "write_zenoh_configs",
           "zenoh_config_path"]
