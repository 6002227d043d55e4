"""The agent's Telemetry message, built from one control step's diagnostics."""

from __future__ import annotations

import math

import numpy as np

from agent.control.pipeline import Diagnostics
from swarm.messages import Cmd, Telemetry, assemble

_NO_ESTIMATES = np.zeros((0, 3), dtype=np.float32)


def telemetry_message(
    *,
    robot_id: int,
    mode: str,
    cmd: Cmd,
    diag: Diagnostics,
    control_us: float,
    estimates: np.ndarray = _NO_ESTIMATES,
    counters: dict[str, int] | None = None,
) -> Telemetry:
    """The Telemetry of one step; ``counters``: the agent's non-zero counts so far.

    Built every tick by every agent, so without the frozen dataclass's ``__init__``
    (:func:`swarm.messages.assemble`: every field named, each of its type), and with the
    vectors as float32 already, the type they travel as (the same bytes as float64 cast on
    encoding)."""
    return assemble(
        Telemetry,
        {
            "t_s": cmd.t_s,
            "tick": cmd.tick,
            "id": robot_id,
            "mode": mode,
            "v_mps": cmd.v_mps,
            "omega_radps": cmd.omega_radps,
            "qp_status": int(diag.qp_status),
            "qp_us": None if math.isnan(diag.qp_us) else diag.qp_us,
            "control_us": control_us,
            "min_h": None if math.isnan(diag.min_h) else diag.min_h,
            "n_constraints": diag.n_constraints,
            "n_active": diag.n_active,
            "z_track": np.array(diag.z_track, dtype=np.float32),
            "z_safe": np.array(diag.z_safe, dtype=np.float32),
            "estimates": estimates,
            "counters": {} if counters is None else counters,
        },
    )
