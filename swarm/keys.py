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

    def peer(self, robot_id: int | str) -> str:
        return self.robot(robot_id, "peer")

    def telemetry(self, robot_id: int | str) -> str:
        return self.robot(robot_id, "telemetry")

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

    def robot_id_of(self, key: str) -> int | None:
        """The robot id in ``{ns}/robot/{id}/{topic}`` or ``{ns}/alive/{role}/{id}``, else None."""
        ns_parts = self.ns.split("/")
        parts = key.split("/")
        if parts[: len(ns_parts)] != ns_parts:
            return None
        rest = parts[len(ns_parts) :]
        if len(rest) == 3 and rest[0] == "robot" and rest[1].isdigit():
            return int(rest[1])
        if len(rest) == 3 and rest[0] == "alive" and rest[2].isdigit():
            return int(rest[2])
        return None
