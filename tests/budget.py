"""How much simulated time the slow suites pay for.

CI runs every slow test, but some of them only need the first seconds of a run to check what
they check (an animation is drawn for every shipped scenario; robots meet within the first
20 s). Those cut their runs to a bounded length by default, which keeps `.ci/run` near its
budget; ``SWARM_TESTS_FULL=1`` runs them whole (the numbers the README and docs quote).
"""

from __future__ import annotations

import dataclasses
import os

from swarm.scenario import Scenario

FULL = os.environ.get("SWARM_TESTS_FULL") == "1"


def bounded(scenario: Scenario, seconds: float) -> Scenario:
    """``scenario`` cut to at most ``seconds`` of simulated time, unless the full suite runs."""
    if FULL or scenario.duration_s <= seconds:
        return scenario
    return dataclasses.replace(scenario, duration_s=seconds)
