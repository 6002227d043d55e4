"""Session opening: the compact Zenoh runtime our nodes start with, and the user's override.

Each case runs in a fresh interpreter: Zenoh reads ``ZENOH_RUNTIME`` once, when a process
starts its first session, so the pytest process itself cannot show both.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from swarm.session import COMPACT_RUNTIME, RUNTIME_ENV

# Open a peer session with open_session and print the names of this process's threads.
_PROBE = """
import json, os, time
from swarm.session import SessionConfig, open_session
with open_session(SessionConfig(mode="peer", listen=("tcp/127.0.0.1:0",))):
    time.sleep(0.3)  # Zenoh spawns its workers lazily
    tasks = os.listdir("/proc/self/task")
    names = [open(f"/proc/self/task/{t}/comm").read().strip() for t in tasks]
    print(json.dumps({"names": names, "env": os.environ.get("ZENOH_RUNTIME")}))
"""


def _threads(env_value: str | None) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if k != RUNTIME_ENV}
    if env_value is not None:
        env[RUNTIME_ENV] = env_value
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _zenoh_threads(names: object) -> set[str]:
    assert isinstance(names, list)
    return {n for n in names if n.split("-")[0] in {"app", "rx", "tx", "net", "acc"}}


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
def test_a_node_starts_the_compact_runtime_by_default() -> None:
    got = _threads(None)
    assert got["env"] == COMPACT_RUNTIME
    zenoh_threads = _zenoh_threads(got["names"])
    # rx, tx, net and the acceptor run on the one app worker: no thread of their own.
    assert zenoh_threads == {"app-0"}


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
def test_zenoh_runtime_set_by_the_user_wins() -> None:
    got = _threads("(app: (worker_threads: 2))")
    assert got["env"] == "(app: (worker_threads: 2))"
    zenoh_threads = _zenoh_threads(got["names"])
    assert {"app-0", "app-1"} <= zenoh_threads
    assert any(n.startswith(("net-", "acc-")) for n in zenoh_threads)  # not handed over
