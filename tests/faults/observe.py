"""A passive Zenoh client for the fault tests: one line per received sample, ``WALL_S KEY``, to
a file (flushed per line). Run as ``python -m tests.faults.observe --connect EP --key KE --out
FILE``; it lets a test see what is on the wire without opening a session in the test process.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import zenoh

from swarm.proc import sigterm_as_interrupt
from swarm.session import client_config, open_session


def read_observed(path: Path) -> list[tuple[float, str]]:
    """The (wall time, key) pairs an observer wrote, in arrival order."""
    out = []
    for line in path.read_text().splitlines():
        wall, _, key = line.partition(" ")
        if key:
            out.append((float(wall), key))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True)
    p.add_argument("--key", action="append", required=True)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    sigterm_as_interrupt()
    lock = threading.Lock()
    with args.out.open("w") as out, open_session(client_config([args.connect])) as session:

        def on_sample(sample: zenoh.Sample) -> None:
            with lock:
                out.write(f"{time.time():.6f} {sample.key_expr}\n")
                out.flush()

        for key in args.key:
            session.declare_subscriber(key, on_sample)
        print("observing", " ".join(args.key), flush=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            return 0


if __name__ == "__main__":
    sys.exit(main())
