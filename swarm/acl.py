"""Zenoh access control for one swarm (``swarm acl SCENARIO --out DIR``): who may say what.

Every process authenticates to the router with its own user name and password (Zenoh's
``transport/auth/usrpwd``) and the router's ``access_control`` section allows each user exactly
the wire contract of its role (DESIGN.md, Processes); everything else is denied:

=============  =====================================================  ==========================
subject        may send (ingress at the router)                       may receive (egress)
=============  =====================================================  ==========================
``agent-K``    put ``robot/K/{cmd_vel,telemetry}``, ``peer/*/*/K``;   ``robot/K/{scan,odom}``,
               its token ``alive/agent/K``; query ``world/join``;     ``peer/*/*/*`` (any cell),
               subscribe to what it may receive, ``alive/world/*``    ``world/{clock,events}``;
                                                                      join replies; world tokens
``world``      put every ``scan``/``odom``, ``world/{truth,clock,     every ``cmd_vel`` and
               events}``; serve and reply ``world/join``; its token   ``telemetry``; join queries;
               ``alive/world/*``; subscribe to what it may receive    agent tokens
``hw-K``       the world's part for robot K only: put ``robot/K/      ``robot/K/cmd_vel``; join
               {scan,odom}``, serve ``world/join``, tokens            queries; agent K's token
               ``alive/hw/K`` and ``alive/world/*``
``dashboard``  subscribe only (no put, no query, no token)            ``world/{truth,events}``,
                                                                      every ``telemetry`` and
                                                                      ``scan``
a link         what the agents behind it may send, together           what they may receive;
``NAME``       (``--link NAME=K,...``; password and certificate)      the world's ``world/join``
``uplink``     at the linked router: the mirror of its link           (by certificate only)
=============  =====================================================  ==========================

A rule is checked twice: when the message enters the router from its sender (ingress) and when it
leaves towards each receiver (egress), so agent 1 can neither put on ``robot/2/cmd_vel`` nor be
sent ``robot/2/scan`` even if it managed to declare the subscriber. Zenoh 1.10's message types:
``put``, ``delete``, ``declare_subscriber``, ``query``, ``declare_queryable``, ``reply``,
``liveliness_token``, ``declare_liveliness_subscriber``, ``liveliness_query``; the grants below
use only what the nodes do (measured on 1.10.2: a liveliness subscriber with history needs no
``liveliness_query``; a declared publisher sends nothing until an egress ``declare_subscriber``
tells it of a matching subscriber, see :func:`with_listeners`).

A client without valid credentials is refused at the handshake (its session does not open).

Wherever a node listens beyond loopback (``swarm router``, ``swarm world --listen``, ``swarm hw
--listen``) access control is on by default (:func:`access_decision`): the node writes
credentials and this access control to a folder (:func:`default_acl_dir`) and enforces it;
``--insecure-open`` turns it off, with a warning.

Everything here is pure (builds dicts) but the files section at the end: :func:`write_acl`, which
writes the files, reading them back, and :func:`claim_agent_credentials`. Every key expression
comes from :class:`swarm.keys.Keys`.

What an agent reads and sends beyond its odometry and commands follows the table of controller
modes (:mod:`swarm.modes`): its ``scan`` only if a mode it may run reads one, every ``peer`` and
a ``put`` on its own only if one reads or publishes them. By default that is every mode of the
table (the world may run a scenario in another mode than its file's); the launcher, which knows
the mode of its run, grants that mode's alone.
"""

from __future__ import annotations

import dataclasses
import fcntl
import ipaddress
import json
import os
import secrets
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from swarm.inputs import read_text
from swarm.keys import DEFAULT_ENDPOINT, Keys
from swarm.modes import MODES, ModeSpec, mode_spec

DEFAULT_LISTEN = DEFAULT_ENDPOINT  # the router listens where the nodes look for it
WORLD = "world"
DASHBOARD = "dashboard"
UPLINK = "uplink"  # a linked router's subject for the swarm's router
ROUTER_CONFIG_FILE = "router.json5"
DICTIONARY_FILE = "credentials.txt"  # the router's user:password list
# `swarm router` does not know the swarm it routes for: its generated access control has
# subjects for this many robots (agent-K and hw-K, K < 16; every shipped scenario has at most 10).
DEFAULT_ROBOTS = 16
MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)


def agent_user(robot_id: int) -> str:
    return f"agent-{robot_id}"


def hw_user(robot_id: int) -> str:
    return f"hw-{robot_id}"


@dataclass(frozen=True)
class Grant:
    """What one subject (a user name) may do: per direction, message type → key expressions."""

    user: str
    ingress: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # the user sends
    egress: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # the user is sent
    # A linked router is named by its TLS certificate's common name too (mutual TLS): both
    # ends of a link can check a certificate, only the opening end presents a password.
    common_name: str | None = None
    password: bool = True  # the subject logs in with user/password (the dictionary has it)

    def __post_init__(self) -> None:
        if not self.user or ":" in self.user or not self.user.isascii():
            raise ValueError(f"user name {self.user!r}: ASCII, non-empty, no ':'")
        if not self.password and self.common_name is None:
            raise ValueError(f"{self.user}: a subject needs a password or a certificate")
        for kind in (*self.ingress, *self.egress):
            if kind not in MESSAGES:
                raise ValueError(f"{self.user}: unknown Zenoh ACL message type {kind!r}")


def _subscribed(receive: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """Egress part of a subscriber: the data it may be sent."""
    return {"put": tuple(receive)}


def agent_grant(keys: Keys, robot_id: int, *, modes: Sequence[ModeSpec] = MODES) -> Grant:
    """Agent K running any of ``modes``: what those modes read and send (swarm.modes)."""
    k = robot_id
    scan = (keys.scan(k),) if any(m.reads_scan for m in modes) else ()
    # Peers travel on the key of their robot's cell (swarm.interest): an agent hears the cells
    # around it, whichever they are, and puts its own Peer in whichever cell it stands in.
    peers = (keys.peers,) if any(m.reads_peers for m in modes) else ()
    own_peer = (keys.peers_of(k),) if any(m.publishes_peer for m in modes) else ()
    receive = (*scan, keys.odom(k), *peers, keys.clock, keys.events)
    return Grant(
        user=agent_user(k),
        ingress={
            "put": (keys.cmd_vel(k), *own_peer, keys.telemetry(k)),
            "declare_subscriber": receive,
            "query": (keys.join,),
            "liveliness_token": (keys.alive("agent", k),),
            "declare_liveliness_subscriber": (keys.alive("world", "*"),),
        },
        egress={
            **_subscribed(receive),
            "reply": (keys.join,),
            "liveliness_token": (keys.alive("world", "*"),),
        },
    )


def world_grant(keys: Keys) -> Grant:
    sensors = (keys.robot("*", "scan"), keys.robot("*", "odom"))
    receive = (keys.robot("*", "cmd_vel"), keys.robot("*", "telemetry"))
    return Grant(
        user=WORLD,
        ingress={
            "put": (*sensors, keys.truth, keys.clock, keys.events),
            "declare_subscriber": receive,
            "declare_queryable": (keys.join,),
            "reply": (keys.join,),
            "liveliness_token": (keys.alive("world", "*"),),
            "declare_liveliness_subscriber": (keys.alive("agent", "*"),),
        },
        egress={
            **_subscribed(receive),
            "query": (keys.join,),
            "liveliness_token": (keys.alive("agent", "*"),),
        },
    )


def hw_grant(keys: Keys, robot_id: int) -> Grant:
    """The hardware adapter of robot K: the world's part for that robot only."""
    k = robot_id
    return Grant(
        user=hw_user(k),
        ingress={
            "put": (keys.scan(k), keys.odom(k)),
            "declare_subscriber": (keys.cmd_vel(k),),
            "declare_queryable": (keys.join,),
            "reply": (keys.join,),
            "liveliness_token": (keys.alive("hw", k), keys.alive("world", "*")),
            "declare_liveliness_subscriber": (keys.alive("agent", k),),
        },
        egress={
            **_subscribed((keys.cmd_vel(k),)),
            "query": (keys.join,),
            "liveliness_token": (keys.alive("agent", k),),
        },
    )


def dashboard_grant(keys: Keys) -> Grant:
    """Read-only: subscribers and nothing else."""
    receive = (keys.truth, keys.events, keys.robot("*", "telemetry"), keys.robot("*", "scan"))
    return Grant(
        user=DASHBOARD, ingress={"declare_subscriber": receive}, egress=_subscribed(receive)
    )


def swarm_grants(
    keys: Keys,
    n_robots: int,
    *,
    hardware: bool = True,
    modes: Sequence[ModeSpec] = MODES,
    links: Mapping[str, Sequence[int]] | None = None,
) -> list[Grant]:
    """Every subject of a swarm of ``n_robots``: agents (running any of ``modes``), the world,
    a dashboard, (if ``hardware``) one hardware adapter per robot, and per entry NAME → robots
    of ``links`` a linked router carrying those robots' agents (:func:`link_grant`)."""
    if n_robots < 1:
        raise ValueError(f"a swarm needs at least one robot, got {n_robots}")
    grants = [agent_grant(keys, k, modes=modes) for k in range(n_robots)]
    grants += [world_grant(keys), dashboard_grant(keys)]
    if hardware:
        grants += [hw_grant(keys, k) for k in range(n_robots)]
    for name, robots in (links or {}).items():
        grants.append(link_grant(keys, name, robots, n_robots=n_robots, modes=modes))
    return with_listeners(grants)


# --- linked routers ------------------------------------------------------------------------------


def _merged(tables: Iterable[Mapping[str, tuple[str, ...]]]) -> dict[str, tuple[str, ...]]:
    out: dict[str, tuple[str, ...]] = {}
    for table in tables:
        for message, key_exprs in table.items():
            out[message] = tuple(dict.fromkeys((*out.get(message, ()), *key_exprs)))
    return out


def link_grant(
    keys: Keys,
    name: str,
    robots: Sequence[int],
    *,
    n_robots: int,
    modes: Sequence[ModeSpec] = MODES,
) -> Grant:
    """A router linked to this one that carries the agents of ``robots`` (its own clients),
    identified by user/password *and* its certificate's common name ``name`` (mutual TLS).

    It may do what those agents may, together, and no more: it speaks for them, the linked
    router checks each of them itself (:func:`uplink_grant` is its side). Routers also tell
    each other of queryables and liveliness subscribers (the world's ``world/join`` and its
    watch on agents' tokens), which a client never needs to be told."""
    bad = [k for k in robots if not 0 <= k < n_robots]
    if bad or not robots:
        raise ValueError(f"link {name}: robots {list(robots)}: need some of 0..{n_robots - 1}")
    agents = [agent_grant(keys, k, modes=modes) for k in dict.fromkeys(robots)]
    egress = _merged(a.egress for a in agents)
    egress["declare_queryable"] = (keys.join,)
    egress["declare_liveliness_subscriber"] = (keys.alive("agent", "*"),)
    return Grant(
        user=name,
        ingress=_merged(a.ingress for a in agents),
        egress=egress,
        common_name=name,
    )


def uplink_grant(keys: Keys, link: Grant, *, upstream_cn: str) -> Grant:
    """The linked router's side of ``link`` (a grant of :func:`swarm_grants` with its
    listeners): the swarm's router, identified by its certificate's common name, may send
    this router what the link may receive, and be sent what the link may send."""
    return Grant(
        user=UPLINK,
        ingress=link.egress,
        egress=link.ingress,
        common_name=upstream_cn,
        password=False,
    )


def linked_router_grants(
    keys: Keys,
    n_robots: int,
    *,
    name: str,
    robots: Sequence[int],
    upstream_cn: str,
    hardware: bool = True,
    modes: Sequence[ModeSpec] = MODES,
) -> list[Grant]:
    """The subjects of a router linked to the swarm's as ``name``: the agents of ``robots``
    (its clients) and the swarm's router (:func:`uplink_grant`), for a swarm's router whose
    grants are ``swarm_grants(keys, n_robots, hardware=hardware, modes=modes)``."""
    full = swarm_grants(keys, n_robots, hardware=hardware, modes=modes, links={name: robots})
    link = next(g for g in full if g.user == name)
    agents = [agent_grant(keys, k, modes=modes) for k in dict.fromkeys(robots)]
    return with_listeners([*agents, uplink_grant(keys, link, upstream_cn=upstream_cn)])


def run_grants(
    keys: Keys, n_robots: int, *, mode: str | None = None, hardware: bool = False
) -> list[Grant]:
    """The subjects of one run: its agents granted what ``mode`` reads and sends (every mode
    if None), the world, a dashboard, and (``hardware``) the hardware adapters."""
    modes = MODES if mode is None else (mode_spec(mode),)
    return swarm_grants(keys, n_robots, hardware=hardware, modes=modes)


def intersects(a: str, b: str) -> bool:
    """Whether two key expressions with whole-chunk ``*`` wildcards (ours) share a key."""
    ca, cb = a.split("/"), b.split("/")
    return len(ca) == len(cb) and all(x == y or "*" in (x, y) for x, y in zip(ca, cb, strict=True))


def with_listeners(grants: Sequence[Grant]) -> list[Grant]:
    """Each grant plus the subscriber declarations its publishers must be told about.

    A Zenoh publisher sends only once the router has told it of a matching subscriber: that
    declaration (e.g. the world's ``robot/*/cmd_vel``) leaves the router towards the
    publisher as an egress ``declare_subscriber``, which must be allowed on the subscriber's
    own key expression. Only declarations flow, not data: agent K still may put nothing but
    its own keys."""
    subscribed = [k for g in grants for k in g.ingress.get("declare_subscriber", ())]
    out = []
    for g in grants:
        puts = g.ingress.get("put", ())
        heard = tuple(dict.fromkeys(s for s in subscribed if any(intersects(s, p) for p in puts)))
        egress = {**g.egress, "declare_subscriber": heard} if heard else g.egress
        out.append(dataclasses.replace(g, egress=egress))
    return out


# --- the Zenoh configuration ------------------------------------------------------------------


def access_control(grants: Iterable[Grant]) -> dict[str, Any]:
    """The router's ``access_control`` section: one subject and one policy per user, one rule
    per (user, direction, message type); anything no rule allows is denied."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for g in grants:
        ids = []
        for flow, table in (("ingress", g.ingress), ("egress", g.egress)):
            for message, key_exprs in table.items():
                rule_id = f"{g.user} {flow} {message}"
                ids.append(rule_id)
                rules.append(
                    {
                        "id": rule_id,
                        "permission": "allow",
                        "flows": [flow],
                        "messages": [message],
                        "key_exprs": list(key_exprs),
                    }
                )
        subject: dict[str, Any] = {"id": g.user}
        if g.password:
            subject["usernames"] = [g.user]
        if g.common_name is not None:  # with a password too: both must match
            subject["cert_common_names"] = [g.common_name]
        subjects.append(subject)
        policies.append({"id": g.user, "rules": ids, "subjects": [g.user]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def router_config(
    grants: Iterable[Grant],
    *,
    listen: Sequence[str],
    dictionary_file: str = DICTIONARY_FILE,
) -> dict[str, Any]:
    """A whole Zenoh router configuration: ``listen`` endpoints, multicast scouting off, the
    user/password dictionary (a path relative to the configuration file's folder is resolved
    by ``swarm router --config``) and the access control."""
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": dictionary_file}}},
        "access_control": access_control(grants),
    }


def new_password() -> str:
    """A random password (URL-safe characters: never a ':', which the dictionary uses)."""
    return secrets.token_urlsafe(24)


def passwords(
    users: Iterable[str],
    *,
    make: Callable[[], str] = new_password,
    known: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """One password per user: its ``known`` one, else a new one."""
    known = known or {}
    out = {u: known[u] if u in known else make() for u in users}
    for user, password in out.items():
        if ":" in password or "\n" in password or not password:
            raise ValueError(f"{user}: a password must be non-empty, without ':' or newline")
    return out


def dictionary(credentials: Mapping[str, str]) -> str:
    """The router's ``dictionary_file``: one ``user:password`` per line."""
    return "".join(f"{user}:{password}\n" for user, password in credentials.items())


def client_credentials(user: str, password: str) -> dict[str, Any]:
    """A subject's credentials file: a Zenoh configuration fragment (any Zenoh client can load
    it with ``-c``; our nodes read it with ``--credentials FILE``)."""
    return {"transport": {"auth": {"usrpwd": {"user": user, "password": password}}}}


def read_credentials(path: Path) -> tuple[str, str]:
    """(user, password) from a credentials file written by :func:`write_acl`."""
    try:
        usrpwd = json.loads(read_text(path, what="credentials"))["transport"]["auth"]["usrpwd"]
        user, password = usrpwd["user"], usrpwd["password"]
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a credentials file ({exc})") from None
    if not (isinstance(user, str) and isinstance(password, str)):
        raise ValueError(f"{path}: user and password must be strings")
    return user, password


# --- who must have access control: a node listening beyond loopback ---------------------------

OPEN_LOOPBACK = "loopback"  # only this machine can reach the listener: open, as ever
CONFIGURED = "configured"  # the operator gave an access control (swarm router --acl/--config)
GENERATE = "generate"  # beyond loopback: generated credentials and access control
INSECURE_OPEN = "insecure-open"  # beyond loopback, open on an explicit flag (with a warning)
LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe")  # file-system locators: this machine only


def is_loopback(endpoint: str) -> bool:
    """Whether only this machine can reach a listener on ``endpoint`` (``proto/host:port``,
    optionally ``#params``): 127.0.0.0/8, ``::1``, ``localhost``, or a Unix socket. An
    unspecified (0.0.0.0, ``[::]``), LAN or named address is not: a name could resolve
    anywhere, and this check looks nothing up."""
    proto, _, rest = endpoint.partition("/")
    if proto in LOCAL_PROTOCOLS:
        return True
    host, sep, _port = rest.split("#", 1)[0].rpartition(":")
    if not sep:
        return False
    host = host.removeprefix("[").removesuffix("]")
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def beyond_loopback(listen: Iterable[str]) -> list[str]:
    """The endpoints of ``listen`` that another machine may reach."""
    return [ep for ep in listen if not is_loopback(ep)]


def access_decision(listen: Sequence[str], *, configured: bool, insecure_open: bool) -> str:
    """How a node listening on ``listen`` is protected (issue 24: wherever a node listens
    beyond loopback, access control is on by default): :data:`CONFIGURED`,
    :data:`OPEN_LOOPBACK`, :data:`GENERATE` or :data:`INSECURE_OPEN`. ValueError when an
    access control is configured and ``insecure_open`` asks for none."""
    if configured and insecure_open:
        raise ValueError("--insecure-open contradicts the access control given (--acl/--config)")
    if configured:
        return CONFIGURED
    if not beyond_loopback(listen):
        return OPEN_LOOPBACK
    return INSECURE_OPEN if insecure_open else GENERATE


def listener_overrides(acl_dir: Path, grants: Iterable[Grant]) -> dict[str, str]:
    """The Zenoh configuration (json5 path → json5 value) that makes a listening session
    enforce ``grants`` against the dictionary in ``acl_dir`` (written by :func:`write_acl`)."""
    return {
        "access_control": json.dumps(access_control(grants)),
        "transport/auth/usrpwd/dictionary_file": json.dumps(
            str((acl_dir / DICTIONARY_FILE).resolve())
        ),
    }


def default_acl_dir() -> Path:
    """Where a listening node writes its generated credentials: ``$XDG_CONFIG_HOME/safeswarm/
    acl`` (``~/.config/safeswarm/acl``), the same folder across restarts so that the clients'
    credentials stay valid."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "safeswarm" / "acl"


def robot_of(user: str) -> int | None:
    """K of an ``agent-K`` user name, else None."""
    prefix = agent_user(0)[:-1]
    rest = user.removeprefix(prefix)
    return int(rest) if rest != user and rest.isdigit() else None


# --- files (the only I/O here) -----------------------------------------------------------------


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to a file only its owner can read (0600 from creation, never wider). A
    file that has that text already is left as it is: an agent's lock on it stays valid
    (:func:`claim_agent_credentials`)."""
    try:
        if path.read_text() == text and path.stat().st_mode & 0o777 == 0o600:
            return
    except (OSError, UnicodeDecodeError):
        pass
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


def known_passwords(out_dir: Path, users: Iterable[str]) -> dict[str, str]:
    """The passwords of ``users`` whose credentials file is in ``out_dir`` already."""
    out = {}
    for user in users:
        path = out_dir / f"{user}.json"
        if path.exists():
            name, password = read_credentials(path)
            if name != user:
                raise ValueError(f"{path}: the credentials of {name!r}, not of {user!r}")
            out[user] = password
    return out


def write_acl(
    out_dir: Path,
    grants: Sequence[Grant],
    *,
    listen: Sequence[str],
    make_password: Callable[[], str] = new_password,
    keep: bool = False,
) -> dict[str, Path]:
    """Write ``router.json5``, ``credentials.txt`` (the router's dictionary) and one
    ``USER.json`` credentials file per subject, all mode 0600; returns name → path.
    ``keep``: a subject whose credentials file exists keeps its password (a node restarted, a
    compose file brought up again: the running clients' credentials stay valid)."""
    out_dir.mkdir(parents=True, exist_ok=True, mode=0o700)  # a new folder: its owner's only
    lock = os.open(out_dir, os.O_RDONLY)  # the folder itself: one writer at a time
    try:
        fcntl.flock(lock, fcntl.LOCK_EX)
        users = [g.user for g in grants if g.password]
        known = known_passwords(out_dir, users) if keep else {}
        return _write_files(
            out_dir, grants, passwords(users, make=make_password, known=known), listen
        )
    finally:
        os.close(lock)  # and so the lock


def _write_files(
    out_dir: Path, grants: Sequence[Grant], creds: Mapping[str, str], listen: Sequence[str]
) -> dict[str, Path]:
    written = {
        "router": out_dir / ROUTER_CONFIG_FILE,
        "dictionary": out_dir / DICTIONARY_FILE,
    }
    config = router_config(grants, listen=listen, dictionary_file=DICTIONARY_FILE)
    _write_private(written["router"], json.dumps(config, indent=2) + "\n")
    _write_private(written["dictionary"], dictionary(creds))
    for user, password in creds.items():
        path = out_dir / f"{user}.json"
        _write_private(path, json.dumps(client_credentials(user, password), indent=2) + "\n")
        written[user] = path
    return written


def claim_agent_credentials(acl_dir: Path) -> tuple[int, Path, IO[str]] | None:
    """The lowest K whose ``agent-K.json`` in ``acl_dir`` no other live process holds, its
    path and the open file that holds it (an exclusive ``flock``, released when the file is
    closed or the process dies, also across containers sharing the folder); None if every
    agent's credentials are held. How replicas started alike (compose) get one robot each."""
    found = sorted(
        (k, p)
        for p in acl_dir.glob(f"{agent_user(0)[:-1]}*.json")
        if (k := robot_of(p.stem)) is not None
    )
    for k, path in found:
        f = path.open()
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            continue
        return k, path, f
    return None
