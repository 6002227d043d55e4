"""Every Zenoh key expression of the wire contract, in one place (DESIGN.md, Key expressions).

No key string is typed anywhere else: nodes, dashboards, tests and the access-control config
all build theirs from :class:`Keys`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

DEFAULT_NAMESPACE = "swarm"
# Where a node finds the router (and a router listens) unless told otherwise: Zenoh's own port.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ROLES = ("world", "agent", "hw", "dashboard")
_CELL_RE = re.compile(r"^-?[0-9]+$")
_NS_RE = re.compile(r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")


@dataclass(frozen=True)
class Keys:
    ns: str = DEFAULT_NAMESPACE

    def __post_init__(self) -> None:
        if not _NS_RE.match(self.ns):
            raise ValueError(f"namespace {self.ns!r}: letters, digits, '_', '-' and '/' only")

    # --- per robot ---------------------------------------------------------------------------
    def robot(self, robot_id: int | str, topic: str) -> str:
        return f"{self.ns}/robot/{robot_id}/{topic}"

    def scan(self, robot_id: int | str) -> str:
        return self.robot(robot_id, "scan")

    def odom(self, robot_id: int | str) -> str:
        return self.robot(robot_id, "odom")

    def cmd_vel(self, robot_id: int | str) -> str:
        return self.robot(robot_id, "cmd_vel")

    def telemetry(self, robot_id: int | str) -> str:
        return self.robot(robot_id, "telemetry")

    # --- Peer, on the key of the cell its robot stands in (swarm.interest) ----------------------
    def peer(self, robot_id: int | str, cell: tuple[int | str, int | str]) -> str:
        return f"{self.ns}/peer/{cell[0]}/{cell[1]}/{robot_id}"

    def peer_cell(self, cell: tuple[int, int]) -> str:
        """Every Peer of one cell: what an agent subscribes to, one cell at a time."""
        return self.peer("*", cell)

    @property
    def peers(self) -> str:
        """Every Peer of every cell (dashboards, access control)."""
        return self.peer("*", ("*", "*"))

    def peers_of(self, robot_id: int | str) -> str:
        """One robot's Peers in whichever cell (what its agent may publish)."""
        return self.peer(robot_id, ("*", "*"))

    # --- world -------------------------------------------------------------------------------
    @property
    def truth(self) -> str:
        return f"{self.ns}/world/truth"

    @property
    def clock(self) -> str:
        return f"{self.ns}/world/clock"

    @property
    def events(self) -> str:
        return f"{self.ns}/world/events"

    @property
    def join(self) -> str:
        return f"{self.ns}/world/join"

    # --- benchmark only (swarm bench e2e's transport floor, swarm.app.bench.e2e): no node uses it
    def bench(self, topic: str) -> str:
        return f"{self.ns}/bench/{topic}"

    # --- liveliness --------------------------------------------------------------------------
    def alive(self, role: str, ident: int | str) -> str:
        if role not in ROLES:
            raise ValueError(f"role {role!r} not in {ROLES}")
        return f"{self.ns}/alive/{role}/{ident}"

    def _rest(self, key: str) -> list[str] | None:
        ns_parts = self.ns.split("/")
        parts = key.split("/")
        return parts[len(ns_parts) :] if parts[: len(ns_parts)] == ns_parts else None

    def robot_id_of(self, key: str) -> int | None:
        """The robot id in ``{ns}/robot/{id}/{topic}``, ``{ns}/peer/{cx}/{cy}/{id}`` or
        ``{ns}/alive/{role}/{id}``, else None."""
        rest = self._rest(key)
        if rest is None:
            return None
        if len(rest) == 3 and rest[0] == "robot" and rest[1].isdigit():
            return int(rest[1])
        if len(rest) == 3 and rest[0] == "alive" and rest[2].isdigit():
            return int(rest[2])
        if self.cell_of(key) is not None and rest[3].isdigit():
            return int(rest[3])
        return None

    def cell_of(self, key: str) -> tuple[int, int] | None:
        """The cell (cx, cy) in ``{ns}/peer/{cx}/{cy}/{id}``, else None."""
        rest = self._rest(key)
        if rest is None or len(rest) != 4 or rest[0] != "peer":
            return None
        if not (_CELL_RE.match(rest[1]) and _CELL_RE.match(rest[2])):
            return None
        return int(rest[1]), int(rest[2])

    def peer_of(self, key: str) -> tuple[int | None, tuple[int, int] | None]:
        """(robot id, cell) of a Peer key, each None where the key has none (one parse: what
        an agent checks of every Peer it reads)."""
        return self.robot_id_of(key), self.cell_of(key)
