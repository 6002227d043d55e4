"""The controller modes: mode name → implementation, one module each.

The names and what each mode reads are the table :data:`swarm.modes.MODES`; this registry is
checked (here, at import, and by tests/unit/agent/test_modes.py) to cover exactly that table.
A new mode is a module here with its state, initial state and ``step``, one line below and one
row in swarm/modes.py.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from agent.control.modes.brake import BrakeMode, BrakeState
from agent.control.modes.cbf import CbfMode, PeerObstacles, ScanObstacles, VisionState
from agent.control.modes.orca import OrcaMode, OrcaState
from agent.control.modes.robotarium import RobotariumMode
from agent.control.modes.tracking import TrackingMode
from agent.control.pipeline import ControlSetup, Mode
from swarm.modes import MODE_NAMES, mode_spec

ModeFactory = Callable[[ControlSetup], Mode[Any]]

REGISTRY: dict[str, ModeFactory] = {
    "tracking": TrackingMode,
    "state": lambda setup: CbfMode(setup, PeerObstacles(setup)),
    "vision": lambda setup: CbfMode(setup, ScanObstacles(setup)),
    "brake": BrakeMode,
    "robotarium": RobotariumMode,
    "orca": OrcaMode,
}
if tuple(REGISTRY) != MODE_NAMES:  # a mode added to one list and not the other
    raise ImportError(f"controller modes {tuple(REGISTRY)} differ from swarm.modes {MODE_NAMES}")


def build_mode(name: str, setup: ControlSetup) -> Mode[Any]:
    """The implementation of mode ``name`` built from ``setup`` (a ValueError if none)."""
    return REGISTRY[mode_spec(name).name](setup)


__all__ = [
    "REGISTRY",
    "BrakeMode",
    "BrakeState",
    "CbfMode",
    "ModeFactory",
    "OrcaMode",
    "OrcaState",
    "RobotariumMode",
    "TrackingMode",
    "VisionState",
    "build_mode",
]
