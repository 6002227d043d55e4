"""Coverage-guided fuzzing of the hardware adapter's CDR input with atheris (optional, not in CI).

    .venv/bin/pip install atheris
    .venv/bin/python -m tests.fuzz.atheris_cdr -atheris_runs=100000 [CORPUS_DIR ...]

The first input byte picks the decoder (LaserScan → Scan, Odometry → Odom, TwistStamped,
Twist), the rest is the CDR payload. Property: MappingError or a message the swarm's own
decoders accept; any other exception is a finding.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import atheris

from tests.fuzz.harness import fuzz

with atheris.instrument_imports():
    from hw_adapter import mapping
    from hw_adapter.mapping import MappingConfig, MappingError, MappingState
    from swarm.messages import Cmd, Odom, Scan

_CFG = MappingConfig()


def _scan(data: bytes) -> Any:
    return mapping.scan_from_cdr(data, MappingState(), _CFG, receive_ns=1)[0]


def _odom(data: bytes) -> Any:
    return mapping.odom_from_cdr(data, MappingState(), _CFG, receive_ns=1)[0]


DECODERS: list[Callable[[bytes], Any]] = [
    _scan,
    _odom,
    lambda d: mapping.velocity_from_cdr(d, "twist_stamped"),
    lambda d: mapping.velocity_from_cdr(d, "twist"),
]


def test_one_input(data: bytes) -> None:
    if not data:
        return
    try:
        out = DECODERS[data[0] % len(DECODERS)](data[1:])
    except MappingError:
        return
    if isinstance(out, Scan | Odom):
        type(out).decode(out.encode())  # what the adapter publishes, the agent accepts
    else:
        assert all(math.isfinite(x) for x in out)


def _seed_corpus() -> str:
    from tests.fakes.ros import laser_scan, odometry

    cmd = Cmd(t_s=0.0, tick=0, v_mps=0.1, omega_radps=0.5)
    seeds = [
        mapping.encode_cdr(laser_scan([1.0] * 360), mapping.LASER_SCAN),
        mapping.encode_cdr(odometry(x=1.0, yaw=0.5, v=0.1), mapping.ODOMETRY),
        mapping.cmd_to_cdr(cmd, _CFG, stamp_ns=10**18),
        mapping.cmd_to_cdr(cmd, MappingConfig(cmd_type="twist"), stamp_ns=0),
    ]
    folder = Path(tempfile.mkdtemp(prefix="atheris-cdr-"))
    for i, cdr in enumerate(seeds):
        (folder / f"seed{i}").write_bytes(bytes([i]) + cdr)
    return str(folder)


def main() -> None:
    fuzz(test_one_input, _seed_corpus)


if __name__ == "__main__":
    main()
