"""``swarm acl`` and ``swarm certs``: the command lines over :mod:`swarm.acl` (router access
control, per-process credentials) and :mod:`swarm.certs` (a test CA and TLS certificates)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarm.acl import (
    DEFAULT_LISTEN,
    ROUTER_CONFIG_FILE,
    agent_user,
    linked_router_grants,
    swarm_grants,
    write_acl,
)
from swarm.args import SCENARIO_HELP, Number, add_n_argument, add_scenario_argument
from swarm.certs import DEFAULT_DAYS, DEFAULT_HOSTS, ROUTER_NAME, write_certs
from swarm.keys import DEFAULT_NAMESPACE, Keys
from swarm.proc import Exit
from swarm.scenario import ScenarioError, load_scenario
from swarm.session import listen_endpoint

CERT_DAYS = Number(int, lo=1, hi=36500)  # a validity of a day to a hundred years


def add_acl_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_argument(p, help=f"{SCENARIO_HELP}: gives N robots")
    add_n_argument(p)
    p.add_argument("--out", type=Path, required=True, help="folder for the files (created)")
    p.add_argument(
        "--listen",
        action="append",
        type=listen_endpoint,
        default=None,
        metavar="ENDPOINT",
        help=f"the router's endpoints in {ROUTER_CONFIG_FILE} (default {DEFAULT_LISTEN})",
    )
    p.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="key expression namespace")
    p.add_argument(
        "--no-hw", action="store_true", help="no hw-K subjects (simulation only: world only)"
    )
    p.add_argument(
        "--link",
        action="append",
        type=link_spec,
        default=None,
        metavar="NAME=K,K,...",
        help="a router linked to this one that carries the agents of robots K (repeatable): "
        "NAME is the common name of its TLS certificate (`swarm certs --client NAME`); it logs "
        "in with NAME.json",
    )
    p.add_argument(
        "--linked",
        type=link_spec,
        default=None,
        metavar="NAME=K,K,...",
        help="write instead the access control of the linked router NAME: the agents of robots "
        "K, and the swarm's router (certificate common name --upstream-cn)",
    )
    p.add_argument(
        "--upstream-cn",
        default=ROUTER_NAME,
        metavar="CN",
        help=f"with --linked: the common name of the swarm router's certificate ({ROUTER_NAME})",
    )
    p.add_argument(
        "--keep",
        action="store_true",
        help="keep the password of every subject whose USER.json is in --out already (running "
        "clients stay valid; docker compose brought up again)",
    )


def run_acl(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(args.scenario, n=args.n)
        keys = Keys(args.namespace)
    except (ScenarioError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    n = len(scenario.robots)
    try:
        if args.linked is not None:
            if args.link:
                raise ValueError("--linked writes a linked router's access control: no --link")
            name, robots = args.linked
            grants = linked_router_grants(
                keys,
                n,
                name=name,
                robots=robots,
                upstream_cn=args.upstream_cn,
                hardware=not args.no_hw,
            )
        else:
            grants = swarm_grants(keys, n, hardware=not args.no_hw, links=dict(args.link or ()))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    try:
        written = write_acl(
            args.out, grants, listen=args.listen or [DEFAULT_LISTEN], keep=args.keep
        )
    except (OSError, ValueError) as exc:
        print(f"error: {args.out}: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    print(f"{len(grants)} subjects for {n} robots of {scenario.name}:")
    for name, path in written.items():
        print(f"  {name:12s} {path}")
    if args.linked is not None:
        print(
            f"run: swarm router --acl {args.out} --connect tls/SWARM_ROUTER:PORT --tls-ca CA "
            f"--tls-cert {args.linked[0]}.pem --tls-key {args.linked[0]}.key --credentials "
            f"{args.linked[0]}.json (from the swarm router's folder); its agents with "
            f"--credentials {args.out}/agent-K.json"
        )
        return 0
    print(
        f"run: swarm router --acl {args.out}; every node with --credentials "
        f"{args.out}/USER.json (e.g. swarm agent --id 0 --credentials "
        f"{args.out}/{agent_user(0)}.json)"
    )
    return 0


def link_spec(value: str) -> tuple[str, tuple[int, ...]]:
    """An argparse ``type=``: ``NAME=K,K,...`` → (NAME, robots)."""
    name, sep, ids = value.partition("=")
    try:
        robots = tuple(int(k) for k in ids.split(","))
    except ValueError:
        robots = ()
    if not sep or not name or ":" in name or not robots or min(robots) < 0:
        raise argparse.ArgumentTypeError(
            f"{value!r}: need NAME=K,K,... (a certificate name, robot ids ≥ 0), e.g. router-b=2,3"
        )
    return name, robots


def add_certs_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="folder for the PEM files (created)")
    p.add_argument(
        "--host",
        action="append",
        default=None,
        help="a name or address clients use to reach the router, repeatable "
        f"(default {' '.join(DEFAULT_HOSTS)})",
    )
    p.add_argument(
        "--client",
        action="append",
        default=None,
        metavar="NAME",
        help="a client certificate for mutual TLS, repeatable (default: one named 'client')",
    )
    p.add_argument(
        "--days", type=CERT_DAYS, default=DEFAULT_DAYS, help="validity (a test deployment)"
    )


def run_certs(args: argparse.Namespace) -> int:
    try:
        paths = write_certs(
            args.out,
            hosts=args.host or DEFAULT_HOSTS,
            clients=args.client or ["client"],
            days=args.days,
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    except ModuleNotFoundError as exc:
        if exc.name != "cryptography":
            raise
        print("error: swarm certs needs cryptography: pip install 'safeswarm[security]'")
        return Exit.BAD_INPUT
    for name, path in paths.items():
        print(f"  {name:12s} {path} (key {path.with_suffix('.key')})")
    d = args.out
    print(
        f"run: swarm router --listen tls/127.0.0.1:7447 --tls-cert {d}/router.pem --tls-key "
        f"{d}/router.key [--tls-ca {d}/ca.pem --mtls]; nodes: --connect tls/127.0.0.1:7447 "
        f"--tls-ca {d}/ca.pem [--tls-cert {d}/NAME.pem --tls-key {d}/NAME.key]"
    )
    return 0
