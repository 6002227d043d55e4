"""The controller modes an agent can run: the one list of them in the project.

Each :class:`ModeSpec` says what a mode reads and sends, which is all that the scenario
validation, the agent's subscriptions, the in-process runner, the ACL and the dashboards need to
know about it. The implementations are in ``agent/control/modes/``, whose registry is checked to
cover exactly this table.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ModeSpec:
    """What one controller mode reads and publishes."""

    name: str
    reads_scan: bool  # reads its robot's own LIDAR scan (subscribes to robot/K/scan)
    reads_peers: bool  # reads its neighbours' Peer messages (subscribes to peer/{cx}/{cy}/*)
    publishes_peer: bool  # publishes its own Peer every tick (for neighbours that read them)
    is_baseline: bool  # a method from the literature, for comparison only
    tracks_robots: bool  # estimates other robots from its scan (telemetry carries estimates)
    description: str


MODES: tuple[ModeSpec, ...] = (
    ModeSpec(
        name="tracking",
        reads_scan=False,
        reads_peers=False,
        publishes_peer=False,
        is_baseline=False,
        tracks_robots=False,
        description="trajectory tracking within the actuator limits; no safety filter",
    ),
    ModeSpec(
        name="state",
        reads_scan=False,
        reads_peers=True,
        publishes_peer=True,
        is_baseline=False,
        tracks_robots=False,
        description="CBF-QP over z against the neighbours' Peer messages and the arena walls",
    ),
    ModeSpec(
        name="vision",
        reads_scan=True,
        reads_peers=False,
        publishes_peer=False,
        is_baseline=False,
        tracks_robots=True,
        description="CBF-QP over z against what the robot's own scan shows (perception)",
    ),
    ModeSpec(
        name="brake",
        reads_scan=True,
        reads_peers=False,
        publishes_peer=False,
        is_baseline=False,
        tracks_robots=False,
        description="first-order CBF-QP over (v, ω) on the closest scan point of each sector",
    ),
    ModeSpec(
        name="robotarium",
        reads_scan=False,
        reads_peers=True,
        publishes_peer=True,
        is_baseline=True,
        tracks_robots=False,
        description="baseline: the Robotarium's barrier certificate on the point ahead",
    ),
    ModeSpec(
        name="orca",
        reads_scan=False,
        reads_peers=True,
        publishes_peer=True,
        is_baseline=True,
        tracks_robots=False,
        description="baseline: ORCA's half-planes on the point ahead",
    ),
)
MODE_NAMES: tuple[str, ...] = tuple(m.name for m in MODES)
_BY_NAME = {m.name: m for m in MODES}


def mode_spec(name: str) -> ModeSpec:
    """The row of ``name``; a ValueError naming the available modes if there is none."""
    spec = _BY_NAME.get(name)
    if spec is None:
        raise ValueError(f"mode {name!r} has no controller (available: {MODE_NAMES})")
    return spec


def find_mode(name: str) -> ModeSpec | None:
    """The row of ``name``, or None (for readers of data that may come from another version)."""
    return _BY_NAME.get(name)
