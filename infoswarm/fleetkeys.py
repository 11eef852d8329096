"""A fleet's keys: its certificate authority, one TLS identity per process, MAVLink keys.

``infoswarm keys init`` writes a fleet directory::

    <fleet>/ca/ca.pem                    the fleet CA's certificate (public: every process)
    <fleet>/ca/ca.key                    its private key (0600; keep it off the aircraft)
    <fleet>/identities/<name>/cert.pem   one identity per process: router, gcs, operator,
    <fleet>/identities/<name>/key.pem    sim, tracker, uav-<id> (key 0600)
    <fleet>/mavlink/uav-<id>.key         the UAV's 32-byte MAVLink 2 signing key, hex (0600)
    <fleet>/fleet.json                   what is in it: the identities, the UAV ids, revoked

An identity's certificate names it twice: the subject common name (what the router's
access-control list matches, ``cert_common_names``) and a DNS subject alternative name
(what TLS name verification checks). The router's certificate also carries the addresses
the companions dial (``--router-host``), since a client verifies the name it connected to.

Keys are ECDSA P-256 (rustls, under Zenoh, accepts it; small and fast to verify). A
private key or a MAVLink key is created with mode 0600 from the first byte (never written
world-readable and then narrowed). Nothing is overwritten unless ``force``.

Rotation and revocation: :func:`revoke` drops a UAV from ``fleet.json`` (the router's ACL
generated from it then has no subject for the UAV: its certificate still passes TLS, but
it may neither put nor subscribe anything) and deletes its identity and MAVLink key;
:func:`issue` re-issues one identity under the same CA. docs/security.md tells the steps.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import os
import re
import secrets
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from infoswarm.errors import InfoswarmError

ROLES = ("router", "gcs", "operator", "sim", "tracker")
"""The identities of a fleet besides its UAVs (``uav-<id>``)."""

MAVLINK_KEY_BYTES = 32
CA_DAYS = 3650
IDENTITY_DAYS = 365
MANIFEST = "fleet.json"

_IDENTITY = re.compile(
    r"^(router|router-[1-9][0-9]?|gcs|operator|sim|tracker|uav-(0|[1-9][0-9]{0,2}))$")
MAX_ROUTERS = 100
"""Routers of one fleet: ``router`` (the ground station's) and ``router-1`` .. ``router-99``,
linked to it (docs/security.md, "Linked routers")."""


class FleetKeysError(InfoswarmError):
    """A fleet directory that cannot be written or read as asked."""


def uav_identity(uav_id: int) -> str:
    if not 0 <= uav_id <= 255:
        raise FleetKeysError(f"UAV id {uav_id} must be in 0..255")
    return f"uav-{uav_id}"


def router_identity(k: int) -> str:
    """The ``k``-th router's identity: ``router`` for the first (0), ``router-<k>`` after."""
    if not 0 <= k < MAX_ROUTERS:
        raise FleetKeysError(f"router number {k} must be in 0..{MAX_ROUTERS - 1}")
    return "router" if k == 0 else f"router-{k}"


def is_router(name: str) -> bool:
    return name == "router" or name.startswith("router-")


def check_identity(name: str) -> str:
    if _IDENTITY.fullmatch(name) is None or (
        name.startswith("uav-") and int(name[4:]) > 255
    ):
        raise FleetKeysError(
            f"identity {name!r} must be one of {', '.join(ROLES)}, router-<1..99> or "
            "uav-<0..255>"
        )
    return name


@dataclass(frozen=True)
class Identity:
    """Where one process's certificate and key are."""

    name: str
    cert: Path
    key: Path


@dataclass(frozen=True)
class Fleet:
    """A fleet directory as written by :func:`init` (paths only; nothing is loaded)."""

    root: Path

    @property
    def ca_cert(self) -> Path:
        return self.root / "ca" / "ca.pem"

    @property
    def ca_key(self) -> Path:
        return self.root / "ca" / "ca.key"

    def identity(self, name: str) -> Identity:
        d = self.root / "identities" / check_identity(name)
        return Identity(name, d / "cert.pem", d / "key.pem")

    def mavlink_key_path(self, uav_id: int) -> Path:
        return self.root / "mavlink" / f"{uav_identity(uav_id)}.key"

    def mavlink_key(self, uav_id: int) -> bytes:
        return read_mavlink_key(self.mavlink_key_path(uav_id))

    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST

    def manifest(self) -> Manifest:
        try:
            data = json.loads(self.manifest_path.read_text())
            return Manifest(
                uavs=tuple(int(u) for u in data["uavs"]),
                roles=tuple(str(r) for r in data["roles"]),
                revoked=tuple(str(r) for r in data.get("revoked", ())),
            )
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise FleetKeysError(f"{self.manifest_path}: not a fleet manifest ({exc})") from exc

    def identities(self) -> tuple[str, ...]:
        """Every identity the fleet admits (revoked ones left out)."""
        m = self.manifest()
        return (*m.roles, *(uav_identity(u) for u in m.uavs))


@dataclass(frozen=True)
class Manifest:
    uavs: tuple[int, ...]
    roles: tuple[str, ...] = ROLES
    revoked: tuple[str, ...] = ()

    def write(self, path: Path) -> None:
        path.write_text(json.dumps(
            {"uavs": list(self.uavs), "roles": list(self.roles), "revoked": list(self.revoked)},
            indent=2,
        ) + "\n")


@dataclass
class Written:
    """What a command wrote, for it to print."""

    paths: list[Path] = field(default_factory=list)

    def add(self, path: Path) -> None:
        self.paths.append(path)


# ---- files ------------------------------------------------------------------------------


def _write_secret(path: Path, data: bytes, force: bool) -> None:
    """Write ``data`` readable by its owner only (0600 from creation on)."""
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    if path.exists() and not force:
        raise FleetKeysError(f"{path} exists; pass --force to overwrite it")
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)  # O_CREAT's mode is masked by umask; this is not
        os.write(fd, data)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def _write_public(path: Path, data: bytes, force: bool) -> None:
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    if path.exists() and not force:
        raise FleetKeysError(f"{path} exists; pass --force to overwrite it")
    path.write_bytes(data)
    path.chmod(0o644)


def read_mavlink_key(path: Path) -> bytes:
    """A MAVLink 2 signing key: 64 hex digits in a file (whitespace ignored)."""
    try:
        text = path.read_text().strip()
        key = bytes.fromhex(text)
    except (OSError, ValueError) as exc:
        raise FleetKeysError(f"{path}: not a MAVLink signing key ({exc})") from exc
    if len(key) != MAVLINK_KEY_BYTES:
        raise FleetKeysError(
            f"{path}: a MAVLink signing key is {MAVLINK_KEY_BYTES} bytes (64 hex digits), "
            f"found {len(key)}"
        )
    return key


# ---- certificates -----------------------------------------------------------------------


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def make_ca(
    name: str, now: dt.datetime, days: int = CA_DAYS
) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([
        x509.NameAttribute(NameOID.ORGANIZATION_NAME, "infoswarm"),
        x509.NameAttribute(NameOID.COMMON_NAME, name),
    ])
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=False, content_commitment=False, key_encipherment=False,
                data_encipherment=False, key_agreement=False, key_cert_sign=True,
                crl_sign=True, encipher_only=False, decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), False)
        .sign(key, hashes.SHA256())
    )
    return cert, key


def make_identity(
    name: str,
    ca_cert: x509.Certificate,
    ca_key: ec.EllipticCurvePrivateKey,
    not_before: dt.datetime,
    not_after: dt.datetime,
    hosts: Sequence[str] = (),
) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    """A leaf certificate for ``name`` (CN and DNS SAN), good as TLS server and client."""
    key = ec.generate_private_key(ec.SECP256R1())
    alt: list[x509.GeneralName] = [x509.DNSName(name)]
    for host in hosts:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            alt.append(x509.DNSName(host))
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "infoswarm"),
            x509.NameAttribute(NameOID.COMMON_NAME, name),
        ]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(not_before)
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True, content_commitment=False, key_encipherment=False,
                data_encipherment=False, key_agreement=True, key_cert_sign=False,
                crl_sign=False, encipher_only=False, decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(
            x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                   ExtendedKeyUsageOID.CLIENT_AUTH]),
            critical=False,
        )
        .add_extension(x509.SubjectAlternativeName(alt), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), False
        )
        .sign(ca_key, hashes.SHA256())
    )
    return cert, key


def _load_ca(fleet: Fleet) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    try:
        cert = x509.load_pem_x509_certificate(fleet.ca_cert.read_bytes())
        key = serialization.load_pem_private_key(fleet.ca_key.read_bytes(), password=None)
    except (OSError, ValueError) as exc:
        raise FleetKeysError(f"{fleet.root}: cannot read the fleet CA ({exc})") from exc
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise FleetKeysError(f"{fleet.ca_key}: not an EC private key")
    return cert, key


# ---- commands ---------------------------------------------------------------------------


def issue(
    fleet: Fleet,
    name: str,
    *,
    hosts: Sequence[str] = (),
    days: int = IDENTITY_DAYS,
    not_before: dt.datetime | None = None,
    force: bool = False,
    written: Written | None = None,
) -> Identity:
    """(Re-)issue one identity under the fleet's CA."""
    ca_cert, ca_key = _load_ca(fleet)
    now = dt.datetime.now(dt.UTC)
    start = not_before if not_before is not None else now - dt.timedelta(minutes=5)
    cert, key = make_identity(
        check_identity(name), ca_cert, ca_key, start, start + dt.timedelta(days=days), hosts
    )
    ident = fleet.identity(name)
    if not force and (ident.cert.exists() or ident.key.exists()):
        raise FleetKeysError(f"{ident.cert.parent} exists; pass --force to overwrite it")
    _write_secret(ident.key, _key_pem(key), force)
    _write_public(ident.cert, cert.public_bytes(serialization.Encoding.PEM), force)
    if written is not None:
        written.add(ident.cert)
        written.add(ident.key)
    return ident


def new_mavlink_key(fleet: Fleet, uav_id: int, *, force: bool = False,
                    written: Written | None = None) -> Path:
    path = fleet.mavlink_key_path(uav_id)
    _write_secret(path, secrets.token_bytes(MAVLINK_KEY_BYTES).hex().encode() + b"\n", force)
    if written is not None:
        written.add(path)
    return path


def init(
    root: Path,
    uavs: Iterable[int],
    *,
    name: str = "infoswarm fleet",
    router_hosts: Sequence[str] = ("localhost", "127.0.0.1"),
    routers: int = 1,
    days: int = IDENTITY_DAYS,
    force: bool = False,
) -> tuple[Fleet, Written]:
    """A new fleet: CA, every role's identity and every UAV's identity and MAVLink key;
    with ``routers`` > 1 also ``router-1`` .. (linked routers, each named for
    ``router_hosts`` too: give another machine's router its own with :func:`add_router`)."""
    fleet = Fleet(root)
    ids = sorted(set(uavs))
    for u in ids:
        uav_identity(u)
    if not force and fleet.manifest_path.exists():
        raise FleetKeysError(f"{root} already holds a fleet; pass --force to replace it")
    root.mkdir(parents=True, exist_ok=True)
    written = Written()
    now = dt.datetime.now(dt.UTC)
    ca_cert, ca_key = make_ca(f"{name} CA", now)
    _write_secret(fleet.ca_key, _key_pem(ca_key), force)
    _write_public(fleet.ca_cert, ca_cert.public_bytes(serialization.Encoding.PEM), force)
    written.add(fleet.ca_cert)
    written.add(fleet.ca_key)
    linked = tuple(router_identity(k) for k in range(1, routers))
    for role in (*ROLES, *linked):
        issue(fleet, role, hosts=router_hosts if is_router(role) else (), days=days,
              force=force, written=written)
    for u in ids:
        issue(fleet, uav_identity(u), days=days, force=force, written=written)
        new_mavlink_key(fleet, u, force=force, written=written)
    Manifest(uavs=tuple(ids), roles=(*ROLES, *linked)).write(fleet.manifest_path)
    written.add(fleet.manifest_path)
    return fleet, written


def add_uav(fleet: Fleet, uav_id: int, *, days: int = IDENTITY_DAYS,
            force: bool = False) -> Written:
    """A new UAV in an existing fleet (its identity and MAVLink key)."""
    m = fleet.manifest()
    written = Written()
    issue(fleet, uav_identity(uav_id), days=days, force=force, written=written)
    new_mavlink_key(fleet, uav_id, force=force, written=written)
    name = uav_identity(uav_id)
    Manifest(uavs=tuple(sorted({*m.uavs, uav_id})), roles=m.roles,
             revoked=tuple(r for r in m.revoked if r != name)).write(fleet.manifest_path)
    written.add(fleet.manifest_path)
    return written


def add_router(fleet: Fleet, k: int, *, hosts: Sequence[str] = ("localhost", "127.0.0.1"),
               days: int = IDENTITY_DAYS, force: bool = False) -> Written:
    """A linked router's identity (``router-<k>``), its certificate naming ``hosts`` (the
    addresses its clients and the other routers dial)."""
    if k < 1:
        raise FleetKeysError("router-<k> counts from 1 (the first router is `router`)")
    m = fleet.manifest()
    name = router_identity(k)
    written = Written()
    issue(fleet, name, hosts=hosts, days=days, force=force, written=written)
    roles = m.roles if name in m.roles else (*m.roles, name)
    Manifest(uavs=m.uavs, roles=roles,
             revoked=tuple(r for r in m.revoked if r != name)).write(fleet.manifest_path)
    written.add(fleet.manifest_path)
    return written


def revoke(fleet: Fleet, name: str) -> list[Path]:
    """Remove an identity from the fleet: out of the manifest (so out of every ACL generated
    from it), its key files deleted. Returns what was deleted."""
    check_identity(name)
    m = fleet.manifest()
    uavs = tuple(u for u in m.uavs if uav_identity(u) != name)
    roles = tuple(r for r in m.roles if r != name)
    if uavs == m.uavs and roles == m.roles:
        raise FleetKeysError(f"{name} is not an identity of the fleet in {fleet.root}")
    Manifest(uavs=uavs, roles=roles, revoked=(*m.revoked, name)).write(fleet.manifest_path)
    gone: list[Path] = []
    ident = fleet.identity(name)
    paths = [ident.key, ident.cert]
    if name.startswith("uav-"):
        paths.append(fleet.mavlink_key_path(int(name[4:])))
    for p in paths:
        if p.exists():
            p.unlink()
            gone.append(p)
    if ident.cert.parent.exists() and not any(ident.cert.parent.iterdir()):
        ident.cert.parent.rmdir()
    return gone
