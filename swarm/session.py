"""Zenoh session configuration for the three roles we use, and opening with a clear error.

* ``router``: an embedded router (a Python session in Zenoh ``router`` mode) listening on
  explicit endpoints — what ``swarm run`` and ``swarm router`` start.
* ``client``: connects to a router; ``connect/timeout_ms`` makes it wait for a router that is
  not up yet (compose starts everything at once) and fail with a clear error after that.
* ``peer``: listens and/or connects directly, no router.

Multicast scouting is off by default everywhere (explicit endpoints only); every session is
opened with :func:`open_session` and closed by its ``with`` block.

Security (README, Security): a session may authenticate with a user name and password
(``transport/auth/usrpwd``; ``swarm acl`` makes one per process and the router's access
control) and use TLS endpoints (``tls/HOST:PORT``; ``swarm certs`` makes a test CA and
certificates). Every node takes the same flags for all of this, added once by
:func:`add_session_arguments` and read by :func:`session_from_args`.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import zenoh

from swarm.acl import (
    GENERATE,
    INSECURE_OPEN,
    Grant,
    access_decision,
    beyond_loopback,
    default_acl_dir,
    listener_overrides,
    read_credentials,
    write_acl,
)
from swarm.args import positive_int
from swarm.inputs import InputFileError, read_text
from swarm.keys import DEFAULT_ENDPOINT, DEFAULT_NAMESPACE

DEFAULT_CONNECT_TIMEOUT_MS = 10_000
# A client that loses its router (restarted, or a link down past the lease) reconnects by
# itself: it retries after 100 ms, the wait doubling up to 500 ms, so it is back within 0.5 s
# of the router listening again (Zenoh's default waits of 1 s doubling up to 4 s are seconds).
CLIENT_RETRY = "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}"


# Zenoh's async runtime, by default six threads per process (rx ×2, tx, app, acceptor, net).
# Our nodes are small processes, many per host (a swarm of agent processes on two cores): each
# message then wakes a thread of its own, and the wake-ups cost more than the message. All of
# them are handed over to one app worker: cheaper messages, fewer late commands in realtime
# and a less busy router (docs/BENCHMARKS.md). A Python callback then runs on that worker,
# beside the transmission of the main thread's puts; lockstep under BLOCK congestion control
# and the whole fault suite run with it (tests/integration, tests/faults). Set ZENOH_RUNTIME
# yourself to override it (Zenoh's own variable, RON syntax).
RUNTIME_ENV = "ZENOH_RUNTIME"
COMPACT_RUNTIME = (
    "(rx: (handover: app), tx: (handover: app), net: (handover: app), acc: (handover: app),"
    " app: (worker_threads: 1))"
)


class SessionError(RuntimeError):
    """A Zenoh session could not be opened (e.g. the router cannot be reached)."""


# Zenoh's link protocols; those of the first set take HOST:PORT (HOST a name, an IPv4 address
# or a bracketed IPv6 one), the others a path or a device.
IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
OTHER_PROTOCOLS = ("unixsock-stream", "unixpipe", "serial", "vsock")
_HOST = re.compile(r"\[[0-9A-Fa-f:.%\w]+\]|[A-Za-z0-9_.-]+")


def check_endpoint(text: str, *, listen: bool = False) -> str:
    """``text`` if it is a Zenoh endpoint ``PROTO/ADDRESS[?metadata][#config]`` whose port, for
    an IP protocol, is in 1..65535 (0 too for ``listen``: any free port); else ValueError
    saying what is wrong. Zenoh itself would report a bad one as an unreachable router (exit 3)
    or, for some (a port of 99999), retry for ever."""
    proto, slash, rest = text.partition("/")
    address = re.split(r"[?#]", rest, maxsplit=1)[0]
    if not slash or not address:
        raise ValueError(f"endpoint {text!r} is not of the form proto/host:port")
    if proto in OTHER_PROTOCOLS:
        return text
    if proto not in IP_PROTOCOLS:
        known = ", ".join((*IP_PROTOCOLS, *OTHER_PROTOCOLS))
        raise ValueError(f"endpoint {text!r}: unknown protocol {proto!r} (Zenoh's: {known})")
    host, colon, port = address.rpartition(":")
    if not colon or not _HOST.fullmatch(host) or not port.isdigit():
        raise ValueError(f"endpoint {text!r} is not of the form {proto}/host:port")
    if not (0 if listen else 1) <= int(port) <= 65535:
        raise ValueError(f"endpoint {text!r}: port {port} is not in {0 if listen else 1}..65535")
    return text


def _endpoint_type(*, listen: bool) -> Any:
    def parse(text: str) -> str:
        try:
            return check_endpoint(text, listen=listen)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = "endpoint"
    return parse


# The argparse types of --connect and --listen flags: a malformed endpoint is exit 2.
connect_endpoint = _endpoint_type(listen=False)
listen_endpoint = _endpoint_type(listen=True)


# Paths in a Zenoh configuration file that name other files: ``swarm router --config FILE``
# resolves them relative to FILE's folder (zenohd would take them relative to its cwd).
DICTIONARY_KEY = "transport/auth/usrpwd/dictionary_file"
_FILE_KEYS = (
    DICTIONARY_KEY,
    "transport/link/tls/root_ca_certificate",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/connect_certificate",
    "transport/link/tls/connect_private_key",
)


@dataclass(frozen=True)
class TlsConfig:
    """PEM files for ``tls/HOST:PORT`` endpoints (``swarm certs`` makes a test set)."""

    root_ca: Path | None = None  # the CA that signed the other side's certificate
    certificate: Path | None = None  # ours: a listener's is required, a client's is for mTLS
    private_key: Path | None = None  # the key of ``certificate``
    # A listener: accept only clients with a certificate signed by root_ca (a client presents
    # its certificate whenever it has one).
    mutual: bool = False

    def __post_init__(self) -> None:
        if (self.certificate is None) != (self.private_key is None):
            raise ValueError("TLS: a certificate needs its private key and the other way round")
        if self.mutual and self.root_ca is None:
            raise ValueError("TLS: mutual authentication needs the CA of the client certificates")

    def insert_into(self, conf: zenoh.Config, *, listening: bool, connecting: bool) -> None:
        tls = "transport/link/tls/"
        if self.root_ca is not None:
            conf.insert_json5(tls + "root_ca_certificate", json.dumps(str(self.root_ca)))
        if self.certificate is not None and self.private_key is not None:
            for side, used in (("listen", listening), ("connect", connecting)):
                if used:
                    conf.insert_json5(f"{tls}{side}_certificate", json.dumps(str(self.certificate)))
                    conf.insert_json5(f"{tls}{side}_private_key", json.dumps(str(self.private_key)))
        # Zenoh presents a client certificate only with enable_mtls (which, on a listener,
        # also demands one from every client).
        presents = connecting and self.certificate is not None
        if listening or presents:
            conf.insert_json5(tls + "enable_mtls", json.dumps(self.mutual or presents))


@dataclass(frozen=True)
class SessionConfig:
    mode: str = "client"  # "router" | "client" | "peer"
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    listen: tuple[str, ...] = ()
    connect_timeout_ms: int = DEFAULT_CONNECT_TIMEOUT_MS
    multicast_scouting: bool = False
    extra: dict[str, str] = field(default_factory=dict)  # json5 path → json5 value
    user: str | None = None  # transport/auth/usrpwd: this process's user name (swarm acl) ...
    password: str | None = None  # ... and password
    tls: TlsConfig | None = None  # certificates for tls/ endpoints
    # A Zenoh configuration file loaded first (swarm router --config: the ACL and the user
    # dictionary); its endpoints are kept unless `listen`/`connect` are given.
    base_file: Path | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("router", "client", "peer"):
            raise ValueError(f"session mode {self.mode!r} is not router, client or peer")
        if (self.user is None) != (self.password is None):
            raise ValueError("a Zenoh user name needs its password and the other way round")
        for ep in self.connect:
            check_endpoint(ep)
        for ep in self.listen:
            check_endpoint(ep, listen=True)

    def to_zenoh(self) -> zenoh.Config:
        conf = zenoh.Config() if self.base_file is None else _load_file(self.base_file)
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        if self.listen or self.base_file is None:
            conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        if self.connect or self.base_file is None:
            conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.user is not None:
            conf.insert_json5("transport/auth/usrpwd/user", json.dumps(self.user))
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(self.password))
        if self.tls is not None:
            self.tls.insert_into(conf, listening=bool(self.listen), connecting=bool(self.connect))
        if self.mode != "router":
            conf.insert_json5("connect/timeout_ms", json.dumps(self.connect_timeout_ms))
        if self.mode == "client":
            conf.insert_json5("connect/retry", CLIENT_RETRY)
        for path, value in self.extra.items():
            conf.insert_json5(path, value)
        return conf


def _load_file(path: Path) -> zenoh.Config:
    """A Zenoh configuration file, its file paths made relative to its own folder. Every file
    it names is read here too: a missing or unreadable one is an InputFileError naming it, not
    a session that fails to open."""
    read_text(path, what="Zenoh configuration")
    try:
        conf = zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        why = str(exc).split(" at ")[0]
        raise SessionError(f"{path}: not a Zenoh configuration ({why})") from None
    for key in _FILE_KEYS:
        value = json.loads(conf.get_json(key))
        if isinstance(value, str):
            named = Path(value) if Path(value).is_absolute() else path.parent.resolve() / value
            read_text(named, what=f"{key.rsplit('/', 1)[-1]} (named by {path})")
            conf.insert_json5(key, json.dumps(str(named)))
    return conf


def file_endpoints(path: Path, which: str) -> list[str]:
    """The ``listen`` or ``connect`` endpoints of a Zenoh configuration file."""
    return list(json.loads(_load_file(path).get_json(f"{which}/endpoints")) or [])


def file_has_access_control(path: Path) -> bool:
    """Whether a Zenoh configuration file enables access control or user authentication."""
    conf = _load_file(path)
    enabled = json.loads(conf.get_json("access_control/enabled"))
    return bool(enabled) or json.loads(conf.get_json(DICTIONARY_KEY)) is not None


def subjects_summary(users: Sequence[str]) -> str:
    """``agent-0…agent-4, world, dashboard, hw-0…hw-4``: numbered users as ranges."""
    groups: dict[str, list[str]] = {}
    for user in users:
        stem, _, number = user.rpartition("-")
        groups.setdefault(f"{stem}-" if number.isdigit() else user, []).append(user)
    return ", ".join(g[0] if len(g) == 1 else f"{g[0]}…{g[-1]}" for g in groups.values())


def secure_listener(
    config: SessionConfig,
    grants: Callable[[], Sequence[Grant]],
    *,
    acl_dir: Path | None,
    insecure_open: bool,
    configured: bool = False,
    log: logging.Logger,
) -> SessionConfig:
    """``config`` as it may listen (issue 24): beyond loopback and without a ``configured``
    access control, with ``grants()`` enforced against credentials written to ``acl_dir``
    (default :func:`~swarm.acl.default_acl_dir`; passwords already there are kept), and where
    they are logged; open on ``insecure_open``, with a warning. ValueError on contradictory
    flags."""
    decision = access_decision(config.listen, configured=configured, insecure_open=insecure_open)
    exposed = ", ".join(beyond_loopback(config.listen))
    if decision == INSECURE_OPEN:
        log.warning(
            "listening on %s with NO access control (--insecure-open): anyone who reaches it "
            "can command every robot and read every sensor",
            exposed,
        )
    if decision != GENERATE:
        return config
    folder = acl_dir or default_acl_dir()
    granted = grants()
    try:
        written = write_acl(folder, granted, listen=config.listen, keep=True)
    except OSError as exc:
        raise ValueError(f"{folder}: cannot write the credentials ({exc.strerror})") from None
    users = [g.user for g in granted]
    log.info(
        "access control on: %s is reachable from other machines, so only %s may connect, each "
        "to its own keys; their credentials are in %s (files 0600): a client connects with "
        "--credentials %s, e.g. swarm agent --connect tcp/HOST:%s --credentials %s; "
        "--insecure-open turns this off",
        exposed,
        subjects_summary(users),
        folder,
        folder / "USER.json",
        beyond_loopback(config.listen)[0].rsplit(":", 1)[-1].split("#")[0],
        written.get(users[0], folder / f"{users[0]}.json"),
    )
    return replace(config, extra={**config.extra, **listener_overrides(folder, granted)})


def router_config(listen: Sequence[str]) -> SessionConfig:
    return SessionConfig(mode="router", listen=tuple(listen), connect=())


def client_config(
    connect: Sequence[str], *, timeout_ms: int = DEFAULT_CONNECT_TIMEOUT_MS
) -> SessionConfig:
    return SessionConfig(mode="client", connect=tuple(connect), connect_timeout_ms=timeout_ms)


def peer_config(*, listen: Sequence[str] = (), connect: Sequence[str] = ()) -> SessionConfig:
    return SessionConfig(mode="peer", listen=tuple(listen), connect=tuple(connect))


def publisher_options(*, lockstep: bool) -> dict[str, Any]:
    """The options of every data publisher (``declare_publisher(key, **options)``).

    Lockstep needs every message: BLOCK, no drop on a busy link. In realtime the latest message
    wins, and BLOCK would let one unreachable subscriber (a robot whose link is cut) hold up its
    publishers through the router, and so every other robot's messages too."""
    return {
        "congestion_control": zenoh.CongestionControl.BLOCK
        if lockstep
        else zenoh.CongestionControl.DROP,
        "reliability": zenoh.Reliability.RELIABLE,
    }


def open_session(config: SessionConfig) -> zenoh.Session:
    """Open a session; raise :class:`SessionError` naming the endpoints when it cannot.

    The first session of a process starts Zenoh's runtime: with :data:`COMPACT_RUNTIME`
    unless ``ZENOH_RUNTIME`` is set already (it is read once, at that moment).
    """
    os.environ.setdefault(RUNTIME_ENV, COMPACT_RUNTIME)
    try:
        return zenoh.open(config.to_zenoh())
    except zenoh.ZError as exc:
        where = ", ".join(config.connect or config.listen)
        raise SessionError(
            f"cannot open a Zenoh {config.mode} session ({where}): {str(exc).split(' at ')[0]}"
        ) from None


# --- the flags every node shares -----------------------------------------------------------------


def credentials_file(value: str) -> tuple[str, str]:
    """An argparse ``type=``: (user, password) from a `swarm acl` credentials file."""
    try:
        return read_credentials(Path(value))
    except (OSError, ValueError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def pem_file(value: str) -> Path:
    """An argparse ``type=``: a readable PEM file (a certificate or a key)."""
    try:
        text = read_text(value, what="PEM file")
    except InputFileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if "-----BEGIN " not in text:
        raise argparse.ArgumentTypeError(f"{value}: not a PEM file (no -----BEGIN line)")
    return Path(value)


def add_session_arguments(p: argparse.ArgumentParser, *, listen: bool = False) -> None:
    """The Zenoh flags of a node: endpoints, namespace, credentials, TLS (once, for all nodes).

    ``listen``: the node may also listen as a router itself (``--listen``; the world does)."""
    g = p.add_argument_group("Zenoh session")
    g.add_argument(
        "--connect",
        action="append",
        type=connect_endpoint,
        default=None,
        metavar="ENDPOINT",
        help=f"router endpoint, repeatable (default {DEFAULT_ENDPOINT}; tls/HOST:PORT: TLS)",
    )
    if listen:
        g.add_argument(
            "--listen",
            action="append",
            type=listen_endpoint,
            default=None,
            metavar="ENDPOINT",
            help="listen as a router on these endpoints (no separate router needed)",
        )
        add_listener_arguments(g)
    g.add_argument(
        "--connect-timeout-ms",
        type=positive_int,
        default=DEFAULT_CONNECT_TIMEOUT_MS,
        help="how long to wait for the router before giving up (exit 3)",
    )
    g.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="key expression namespace")
    g.add_argument(
        "--credentials",
        type=credentials_file,
        default=None,
        metavar="FILE",
        help="user name and password from a file written by `swarm acl` (e.g. agent-0.json)",
    )
    g.add_argument("--user", default=None, help="Zenoh user name (with --password)")
    g.add_argument(
        "--password", default=None, help="Zenoh password (visible to ps: prefer --credentials)"
    )
    g.add_argument("--tls-ca", type=pem_file, default=None, metavar="PEM", help="CA of the router")
    g.add_argument(
        "--tls-cert",
        type=pem_file,
        default=None,
        metavar="PEM",
        help="this node's certificate (mutual TLS, with --tls-key)",
    )
    g.add_argument("--tls-key", type=pem_file, default=None, metavar="PEM", help="its private key")


def add_listener_arguments(g: argparse._ActionsContainer) -> None:
    """The access control flags of a node that listens (``swarm router``, ``--listen``)."""
    g.add_argument(
        "--acl-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="where a listener beyond loopback writes its generated credentials and access "
        "control (default $XDG_CONFIG_HOME/safeswarm/acl, i.e. ~/.config/safeswarm/acl)",
    )
    g.add_argument(
        "--insecure-open",
        action="store_true",
        help="listen beyond loopback WITHOUT access control: anyone who reaches the port may "
        "drive every robot",
    )


def session_from_args(args: argparse.Namespace) -> SessionConfig:
    """The SessionConfig of :func:`add_session_arguments`' flags: a client of ``--connect``
    (default :data:`DEFAULT_ENDPOINT`), or a router if ``--listen`` is given. Raises
    ValueError on inconsistent flags (a user without a password, a certificate without key)."""
    user, password = args.credentials or (None, None)
    user = args.user if args.user is not None else user
    password = args.password if args.password is not None else password
    tls = None
    if args.tls_ca or args.tls_cert or args.tls_key:
        tls = TlsConfig(root_ca=args.tls_ca, certificate=args.tls_cert, private_key=args.tls_key)
    listen = tuple(getattr(args, "listen", None) or ())
    return SessionConfig(
        mode="router" if listen else "client",
        connect=tuple(args.connect or (() if listen else (DEFAULT_ENDPOINT,))),
        listen=listen,
        connect_timeout_ms=args.connect_timeout_ms,
        user=user,
        password=password,
        tls=tls,
    )
