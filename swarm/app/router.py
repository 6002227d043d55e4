"""The embedded Zenoh router (``swarm router``): a Python session in ``router`` mode.

``--config FILE`` loads a Zenoh configuration file first (``swarm acl`` writes one with the
access control and the user dictionary; file paths in it are relative to its folder);
``--acl DIR`` is ``--config DIR/router.json5``. ``--listen`` replaces the file's endpoints;
``--tls-cert/--tls-key`` (and ``--tls-ca --mtls``) serve ``tls/`` endpoints. ``--connect`` links it
to other routers: one swarm over several hosts, each with its own router; with access control
on both, the link is mutual TLS (``--tls-cert`` is then this router's client certificate too)
and ``--credentials`` the password it presents (``swarm acl --link``/``--linked``).

Listening beyond loopback without an access control of its own (``--acl``, or a ``--config``
with one), the router generates credentials for ``--robots`` robots and enforces them
(:func:`swarm.session.secure_listener`); ``--insecure-open`` keeps it open, with a warning.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from swarm.acl import DEFAULT_ROBOTS, ROUTER_CONFIG_FILE, run_grants
from swarm.args import robot_count
from swarm.keys import DEFAULT_NAMESPACE, Keys
from swarm.proc import Exit, add_log_arguments, setup_logging, stop_on_signals
from swarm.session import (
    CLIENT_RETRY,
    DEFAULT_ENDPOINT,
    SessionConfig,
    SessionError,
    TlsConfig,
    add_listener_arguments,
    credentials_file,
    file_endpoints,
    file_has_access_control,
    listen_endpoint,
    open_session,
    pem_file,
    secure_listener,
)

log = logging.getLogger("router")


def add_router_arguments(p: argparse.ArgumentParser) -> None:
    add_log_arguments(p)
    p.add_argument(
        "--listen",
        action="append",
        type=listen_endpoint,
        default=None,
        metavar="ENDPOINT",
        help=f"endpoint(s) to listen on (default: the config file's, else {DEFAULT_ENDPOINT})",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="another router to link to (repeatable): a swarm over several hosts, each with its "
        "own router (docs/guides/network.md)",
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="a Zenoh configuration file loaded first (e.g. the router.json5 of `swarm acl`)",
    )
    src.add_argument(
        "--acl",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"a `swarm acl` folder: --config DIR/{ROUTER_CONFIG_FILE}",
    )
    p.add_argument(
        "--tls-cert", type=pem_file, default=None, metavar="PEM", help="for tls/ endpoints"
    )
    p.add_argument("--tls-key", type=pem_file, default=None, metavar="PEM", help="its private key")
    p.add_argument(
        "--tls-ca", type=pem_file, default=None, metavar="PEM", help="CA of client certs"
    )
    p.add_argument(
        "--mtls", action="store_true", help="accept only clients with a certificate from --tls-ca"
    )
    p.add_argument(
        "--credentials",
        type=credentials_file,
        default=None,
        metavar="FILE",
        help="the user name and password this router presents on its --connect links (the "
        "NAME.json of `swarm acl --link NAME=...` at the router it links to)",
    )
    add_listener_arguments(p)
    p.add_argument(
        "--robots",
        type=robot_count,
        default=DEFAULT_ROBOTS,
        metavar="N",
        help="robots 0..N-1 of the generated access control (agent-K, hw-K)",
    )
    p.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="key expression namespace")


def config_from_args(args: argparse.Namespace) -> SessionConfig:
    """The router's session; ValueError or SessionError on bad input."""
    base = args.config or (args.acl / ROUTER_CONFIG_FILE if args.acl else None)
    # Read (with the files it names) before anything opens: a bad file is exit 2.
    file_listen = file_endpoints(base, "listen") if base is not None else []
    listen = args.listen or file_listen or [DEFAULT_ENDPOINT]
    tls = None
    if args.tls_cert or args.tls_key or args.tls_ca or args.mtls:
        tls = TlsConfig(
            root_ca=args.tls_ca,
            certificate=args.tls_cert,
            private_key=args.tls_key,
            mutual=args.mtls,
        )
    connect = tuple(args.connect or ())
    if args.credentials is not None and not connect:
        raise ValueError("--credentials are for the links of --connect: give --connect too")
    user, password = args.credentials or (None, None)
    config = SessionConfig(
        mode="router",
        listen=tuple(listen),
        connect=connect,
        user=user,
        password=password,
        tls=tls,
        base_file=base,
        # A linked router retries its link as briskly as a client does (Zenoh's default for a
        # router waits up to 4 s between attempts): a host whose link returns rejoins quickly.
        extra={"connect/retry": CLIENT_RETRY} if connect else {},
    )
    return secure_listener(
        config,
        lambda: run_grants(Keys(args.namespace), args.robots, hardware=True),
        acl_dir=args.acl_dir,
        insecure_open=args.insecure_open,
        configured=base is not None and file_has_access_control(base),
        log=log,
    )


def run_from_args(args: argparse.Namespace) -> int:
    setup_logging("router", args.log_level)
    try:
        config = config_from_args(args)
    except (ValueError, SessionError) as exc:
        log.error("%s", exc)
        return Exit.BAD_INPUT
    stop = stop_on_signals()
    try:
        with open_session(config):
            log.info(
                "listening on %s%s%s",
                ", ".join(config.listen),
                f", linked to {', '.join(config.connect)}" if config.connect else "",
                f" (configuration {config.base_file})" if config.base_file else "",
            )
            while not stop.wait(0.5):
                pass
    except SessionError as exc:
        log.error("%s", exc)
        return Exit.NO_ROUTER
    return 0
