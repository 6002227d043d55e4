#!/usr/bin/env python3
"""Healthcheck of a safeswarm container, read from the kernel's socket table.

    swarm-healthcheck --connected tcp/router:7447   # an established TCP connection to port 7447
    swarm-healthcheck --listening 9090              # a TCP socket listening on port 9090

All processes of a container share its network namespace, so ``/proc/net/tcp`` and
``/proc/net/tcp6`` list exactly that container's sockets: a Zenoh client whose session is up
holds an established connection to its router's port (it drops it when the router or the session
goes), and a server that is up listens on its port. The script uses only the standard library and
opens no Zenoh session of its own, because Docker runs it every few seconds in every container
(about 30 ms of CPU each). Exit status 0: healthy; 1: not, with the reason on stderr.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

TCP_TABLES = (Path("/proc/net/tcp"), Path("/proc/net/tcp6"))
ESTABLISHED, LISTEN = "01", "0A"  # the kernel's TCP state codes (include/net/tcp_states.h)


def sockets(tables: Sequence[Path] = TCP_TABLES) -> Iterator[tuple[int, int, str]]:
    """(local port, remote port, state code) of every TCP socket in these tables."""
    for table in tables:
        try:
            lines = table.read_text().splitlines()[1:]  # the first line is a header
        except FileNotFoundError:  # no IPv6 in this kernel
            continue
        for line in lines:
            fields = line.split()
            if len(fields) < 4:
                continue
            local, remote, state = fields[1], fields[2], fields[3]
            yield int(local.rsplit(":", 1)[1], 16), int(remote.rsplit(":", 1)[1], 16), state


def endpoint_port(endpoint: str) -> int:
    """The port of a Zenoh endpoint such as ``tcp/router:7447`` or ``tcp/[::1]:7447``."""
    try:
        return int(endpoint.rsplit(":", 1)[1].split("#", 1)[0])
    except (IndexError, ValueError):
        raise ValueError(f"endpoint {endpoint!r} is not of the form proto/host:port") from None


def problems(
    *, connected: Sequence[int], listening: Sequence[int], tables: Sequence[Path] = TCP_TABLES
) -> list[str]:
    """What is missing: one line per port with no established connection / no listener."""
    table = list(sockets(tables))
    out = [
        f"no established TCP connection to port {port}"
        for port in connected
        if not any(r == port and st == ESTABLISHED for _, r, st in table)
    ]
    out += [
        f"nothing listens on TCP port {port}"
        for port in listening
        if not any(lp == port and st == LISTEN for lp, _, st in table)
    ]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarm-healthcheck", description=__doc__.splitlines()[0])
    p.add_argument(
        "--connected",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="healthy only with an established TCP connection to this endpoint's port",
    )
    p.add_argument(
        "--listening",
        action="append",
        default=[],
        type=int,
        metavar="PORT",
        help="healthy only with a TCP socket listening on this port",
    )
    args = p.parse_args(argv)
    if not args.connected and not args.listening:
        p.error("give at least one --connected ENDPOINT or --listening PORT")
    try:
        connected = [endpoint_port(ep) for ep in args.connected]
    except ValueError as exc:
        p.error(str(exc))
    missing = problems(connected=connected, listening=args.listening)
    for line in missing:
        print(f"unhealthy: {line}", file=sys.stderr)
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
