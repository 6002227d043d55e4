"""The embedded Zenoh router (``swarm router``): a Python session in ``router`` mode.

``--config FILE`` loads a Zenoh configuration file first (``swarm acl`` writes one with the
access control and the user dictionary; file paths in it are relative to its folder);
``--acl DIR`` is ``--config DIR/router.json5``. ``--listen`` replaces the file's endpoints;
``--tls-cert/--tls-key`` (and ``--tls-ca --mtls``) serve ``tls/`` endpoints.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from swarm.acl import ROUTER_CONFIG_FILE
from swarm.proc import Exit, add_log_arguments, setup_logging, stop_on_signals
from swarm.session import (
    DEFAULT_ENDPOINT,
    SessionConfig,
    SessionError,
    TlsConfig,
    file_endpoints,
    listen_endpoint,
    open_session,
    pem_file,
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
    return SessionConfig(mode="router", listen=tuple(listen), connect=(), tls=tls, base_file=base)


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
                "listening on %s%s",
                ", ".join(config.listen),
                f" (configuration {config.base_file})" if config.base_file else "",
            )
            while not stop.wait(0.5):
                pass
    except SessionError as exc:
        log.error("%s", exc)
        return Exit.NO_ROUTER
    return 0
