"""Message factories: one valid sample of every swarm message type (codec round trips, fuzz
seeds)."""

from __future__ import annotations

import math

import numpy as np

from swarm.messages import (
    Assignment,
    Clock,
    Cmd,
    Event,
    JoinRequest,
    Message,
    Odom,
    Peer,
    Scan,
    Telemetry,
    Truth,
)

SAMPLES: list[Message] = [
    Odom(t_s=1.5, tick=75, x_m=-1.0, y_m=2.0, theta_rad=0.3, v_mps=0.2, omega_radps=-0.1),
    Cmd(t_s=1.5, tick=75, v_mps=0.2, omega_radps=1.0),
    Scan(
        t_s=0.1,
        tick=5,
        angle_min_rad=0.0,
        angle_increment_rad=2 * math.pi / 360,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=np.where(np.arange(360) % 7 == 0, np.inf, 1.25).astype(np.float32),
    ),
    Peer(
        t_s=1.0,
        tick=50,
        id=3,
        x_m=0.5,
        y_m=-0.5,
        vx_mps=0.1,
        vy_mps=0.0,
        ax_mps2=0.0,
        ay_mps2=0.2,
        radius_m=0.15,
    ),
    Telemetry(
        t_s=1.0,
        tick=50,
        id=3,
        mode="state",
        v_mps=0.2,
        omega_radps=0.1,
        qp_status=1,
        qp_us=None,
        control_us=80.0,
        min_h=0.4,
        n_constraints=4,
        n_active=1,
        z_track=np.array([0.1, 0.0]),
        z_safe=np.array([0.05, 0.02]),
        estimates=np.zeros((2, 3)),
        counters={"decode_errors": 2, "implausible": 1},
    ),
    Truth(
        t_s=1.0,
        tick=50,
        pose=np.ones((4, 3)),
        velocity=np.zeros((4, 2)),
        obstacles=np.zeros((0, 3)),
    ),
    Clock(t_s=1.0, tick=50, realtime=False),
    Event(t_s=1.0, tick=50, type="agent_left", robot=2, detail=""),
    Event(t_s=1.0, tick=50, type="run_started", robot=None, detail="5 robots"),
    JoinRequest(want_id=None, name="agent-auto", rejoin=False),
    JoinRequest(want_id=4, name="agent-4", rejoin=True, token="9f" * 16),
    Assignment(
        ok=True,
        id=1,
        error="",
        scenario={"name": "x", "robots": []},
        clock="lockstep",
        t0_s=0.0,
        token="a5" * 16,
    ),
]


class FakeSample:
    """What a node's Zenoh callback reads of a sample: its key expression, payload bytes and
    (none) timestamp — to call a callback directly, without a session."""

    class _Payload:
        def __init__(self, data: bytes) -> None:
            self._data = data

        def to_bytes(self) -> bytes:
            return self._data

    def __init__(self, key: str, data: bytes) -> None:
        self.key_expr = key
        self.payload = FakeSample._Payload(data)
        self.timestamp = None
        self.attachment = None
