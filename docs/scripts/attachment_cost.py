"""What the claim token costs per command (docs/decisions.md, "Claim tokens").

``python docs/scripts/attachment_cost.py [--rounds 12] [--puts 5000]``: a router session and a
client session on loopback, a matched subscriber; an encoded Cmd put with and without the
32-byte claim token as its attachment, the two alternating round by round (so that the load
of a shared machine falls on both alike); the median µs per put of each, and the receiving
check (the attachment's bytes and the constant-time compare) per command.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence

import zenoh

from swarm.app.launcher import free_tcp_port
from swarm.join import ClaimTable, Grant, presented_token, token_attachment
from swarm.messages import Cmd
from swarm.session import client_config, open_session, publisher_options, router_config


class _Sample:
    def __init__(self, attachment: bytes) -> None:
        self.attachment = zenoh.ZBytes(attachment)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=12)
    p.add_argument("--puts", type=int, default=5000)
    args = p.parse_args(argv)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    payload = Cmd(t_s=1.0, tick=50, v_mps=0.2, omega_radps=1.0).encode()
    table = ClaimTable(range(5), serves_all=True)
    grant = table.decide(1, rejoin=False, now_s=0.0)
    assert isinstance(grant, Grant)
    claim = token_attachment(grant.token)
    per_put: dict[str, list[float]] = {"no attachment": [], "claim token": []}
    received = 0

    def on_sample(_sample: zenoh.Sample) -> None:
        nonlocal received
        received += 1

    with open_session(router_config([ep])) as router, open_session(client_config([ep])) as client:
        router.declare_subscriber("bench/attachment", on_sample)
        pub = client.declare_publisher("bench/attachment", **publisher_options(lockstep=True))
        while not pub.matching_status.matching:
            time.sleep(0.01)
        for r in range(args.rounds):
            order = ("no attachment", "claim token") if r % 2 else ("claim token", "no attachment")
            for label in order:
                attachment = claim if label == "claim token" else None
                t0 = time.perf_counter_ns()
                for _ in range(args.puts):
                    pub.put(payload, attachment=attachment)
                per_put[label].append((time.perf_counter_ns() - t0) / args.puts * 1e-3)
                time.sleep(0.05)
        time.sleep(0.5)
    for label, us in per_put.items():
        print(f"{label:>14}: {statistics.median(us):.2f} µs/put (median of {len(us)} rounds)")
    print(f"{received} of {2 * args.rounds * args.puts} puts received")
    sample = _Sample(claim)
    n = 100_000
    t0 = time.perf_counter_ns()
    for _ in range(n):
        table.accepts(1, presented_token(sample))  # type: ignore[arg-type]
    print(f"receiving check: {(time.perf_counter_ns() - t0) / n * 1e-3:.2f} µs/command")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
