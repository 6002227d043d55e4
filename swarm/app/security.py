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
    swarm_grants,
    write_acl,
)
from swarm.args import SCENARIO_HELP, Number, add_n_argument, add_scenario_argument
from swarm.certs import DEFAULT_DAYS, DEFAULT_HOSTS, write_certs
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
    grants = swarm_grants(keys, len(scenario.robots), hardware=not args.no_hw)
    try:
        written = write_acl(
            args.out, grants, listen=args.listen or [DEFAULT_LISTEN], keep=args.keep
        )
    except (OSError, ValueError) as exc:
        print(f"error: {args.out}: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    print(f"{len(grants)} subjects for {len(scenario.robots)} robots of {scenario.name}:")
    for name, path in written.items():
        print(f"  {name:12s} {path}")
    print(
        f"run: swarm router --acl {args.out}; every node with --credentials "
        f"{args.out}/USER.json (e.g. swarm agent --id 0 --credentials "
        f"{args.out}/{agent_user(0)}.json)"
    )
    return 0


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
