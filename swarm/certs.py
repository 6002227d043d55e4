"""A private CA and certificates for a test deployment over TLS (``swarm certs --out DIR``).

Writes (PEM; private keys mode 0600):

* ``ca.pem`` / ``ca.key``: a self-signed CA (ECDSA P-256) — give ``ca.pem`` to every node
  (``--tls-ca``); keep ``ca.key`` off the robots;
* ``router.pem`` / ``router.key``: the router's certificate, its subject alternative names the
  ``--host`` names and addresses (default 127.0.0.1 and localhost) — a client checks that the
  host it connects to is one of them;
* ``NAME.pem`` / ``NAME.key`` per ``--client NAME``: client certificates for mutual TLS
  (``swarm router --mtls``; clients add ``--tls-cert/--tls-key``).

For a test deployment only: short validity (``--days``, default 30) and no revocation. Needs the
``cryptography`` package (``pip install 'safeswarm[security]'``), imported only when certificates
are made, so that ``swarm`` itself starts without it.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import ec

DEFAULT_HOSTS = ("127.0.0.1", "localhost")
DEFAULT_DAYS = 30  # validity of a test deployment's certificates
CA_NAME = "safeswarm test CA"
ROUTER_NAME = "router"  # the router certificate: its file name and common name


@dataclass(frozen=True)
class Issued:
    """A certificate and its private key, PEM-encoded."""

    cert_pem: bytes
    key_pem: bytes


def _name(common_name: str) -> x509.Name:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "safeswarm"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def _san(hosts: Sequence[str]) -> x509.SubjectAlternativeName:
    from cryptography import x509

    names: list[x509.GeneralName] = []
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _key_usage(*, ca: bool) -> x509.KeyUsage:
    from cryptography import x509

    return x509.KeyUsage(
        digital_signature=not ca,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


def make_ca(
    *, common_name: str = CA_NAME, days: int = DEFAULT_DAYS, now: dt.datetime | None = None
) -> Issued:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    now = now or dt.datetime.now(dt.UTC)
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(common_name))
        .issuer_name(_name(common_name))
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_key_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return Issued(cert.public_bytes(serialization.Encoding.PEM), _pem_key(key))


def issue(
    ca: Issued,
    common_name: str,
    *,
    hosts: Sequence[str] = (),
    server: bool,
    days: int = DEFAULT_DAYS,
    now: dt.datetime | None = None,
) -> Issued:
    """A leaf certificate signed by ``ca``: a server's (``hosts`` in its subject alternative
    names) or a client's (its name as the only SAN: TLS libraries ignore the common name)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    now = now or dt.datetime.now(dt.UTC)
    ca_cert = x509.load_pem_x509_certificate(ca.cert_pem)
    ca_key = serialization.load_pem_private_key(ca.key_pem, password=None)
    assert isinstance(ca_key, ec.EllipticCurvePrivateKey)
    key = ec.generate_private_key(ec.SECP256R1())
    usage = ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH
    san_hosts = list(hosts) if server else [*hosts, common_name]
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(common_name))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_key_usage(ca=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
        .add_extension(_san(san_hosts), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    return Issued(cert.public_bytes(serialization.Encoding.PEM), _pem_key(key))


def _write(path: Path, data: bytes, *, private: bool) -> None:
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def write_certs(
    out_dir: Path,
    *,
    hosts: Sequence[str] = DEFAULT_HOSTS,
    clients: Sequence[str] = ("client",),
    days: int = DEFAULT_DAYS,
) -> dict[str, Path]:
    """Make and write the CA, the router's and the clients' certificates; name → cert path."""
    for name in ("ca", "router", *clients):
        if not name or "/" in name or name.startswith("."):
            raise ValueError(f"certificate name {name!r}: a plain file name, please")
    if len({"ca", "router", *clients}) != 2 + len(clients):
        raise ValueError("client names must be unique and not 'ca' or 'router'")
    if not hosts:
        raise ValueError("the router certificate needs at least one host name or address")
    out_dir.mkdir(parents=True, exist_ok=True)
    ca = make_ca(days=days)
    issued = {"ca": ca, ROUTER_NAME: issue(ca, ROUTER_NAME, hosts=hosts, server=True, days=days)}
    for name in clients:
        issued[name] = issue(ca, name, server=False, days=days)
    paths = {}
    for name, pair in issued.items():
        _write(out_dir / f"{name}.pem", pair.cert_pem, private=False)
        _write(out_dir / f"{name}.key", pair.key_pem, private=True)
        paths[name] = out_dir / f"{name}.pem"
    return paths
