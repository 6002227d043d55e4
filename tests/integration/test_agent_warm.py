"""An agent's controller is ready when it is built: its first step on scans from the wire
compiles nothing (agent/node.py declares the agent's liveliness token only after building it,
and the world starts tick 0 on that token).

In a process of its own, so that no earlier test has compiled the kernels for these types
already: numba specialises a kernel on its arguments' types, a read-only array (a decoded scan)
being another type than a writable one."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.integration.procs import ENV

# On a fresh clone's cold numba cache the probe compiles the perception kernels (once for every
# later process: the cache is on disk), a minute or more on a loaded machine; seconds after.
pytestmark = pytest.mark.timeout(600)

PROBE = """
import math
import numpy as np
from numba.core.registry import CPUDispatcher
import agent.control.perception as p, agent.control.perception.segmentation as s
import agent.control.perception.tracking as t
from agent.build import build_controller
from agent.control.pipeline import Observation
from swarm.messages import Odom, Scan
from swarm.scenario import load_scenario

def compiled():
    return sum(len(d.overloads) for m in (p, s, t) for d in vars(m).values()
               if isinstance(d, CPUDispatcher))

scenario = load_scenario("vision")
controller = build_controller(scenario, 0)
before = compiled()
assert before > 0, "no kernel compiled at start-up"
state, start = controller.initial_state(), scenario.robots[0].start
for tick in range(3):
    ranges = np.full(360, np.inf, dtype=np.float32)
    ranges[170:190] = 1.0  # an object behind the robot: segments, a detection, a track
    scan = Scan(t_s=0.1 * tick, tick=tick, angle_min_rad=0.0, angle_increment_rad=2 * math.pi / 360,
                range_min_m=0.12, range_max_m=3.5, ranges_m=ranges)
    odom = Odom(t_s=0.1 * tick, tick=tick, x_m=start.x_m, y_m=start.y_m,
                theta_rad=start.theta_rad, v_mps=0.0, omega_radps=0.0)
    obs = Observation(odom=odom, scan=Scan.decode(scan.encode()))
    _, state, _ = controller.step(state, obs)
print("compiled at start-up", before, "after the first steps", compiled())
assert compiled() == before, "the first steps on decoded scans compiled kernels again"
"""


def test_first_steps_on_decoded_scans_compile_nothing() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", PROBE], env=ENV, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
