"""The embedded Zenoh router (``swarm router``): a Python session in ``router`` mode."""

from __future__ import annotations

import argparse
import logging
import signal
import threading

from swarm.session import open_session, router_config

log = logging.getLogger("router")


def add_router_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="endpoint(s) to listen on (default tcp/127.0.0.1:7447)",
    )


def run_from_args(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s router %(levelname)s %(message)s")
    listen = args.listen or ["tcp/127.0.0.1:7447"]
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with open_session(router_config(listen)):
        log.info("listening on %s", ", ".join(listen))
        while not stop.wait(0.5):
            pass
    return 0
