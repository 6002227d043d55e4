"""Fault injection on a node's receive path: drop and delay incoming samples (tests, chaos runs).

A node that is given an active :class:`FaultConfig` passes every sample it subscribes to
through one :class:`FaultInjector` before its own handler sees it: a seeded share of them is
dropped, and every one that is kept arrives ``delay_s`` later than Zenoh delivered it. The
node's code past the injector is unchanged, so what is tested is the node's real handling of
loss and stale data. Configured by CLI flags (``swarm agent --inject-loss 0.3
--inject-delay-ms 50``) or, where a launcher starts the node, by the environment variables
``SWARM_INJECT_LOSS``, ``SWARM_INJECT_DELAY_MS`` and ``SWARM_INJECT_SEED`` (a flag wins).

Delayed samples wait in one heap served by one daemon thread per injector, which calls the
handler at the sample's due time, in due-time order (so a constant delay keeps the order).
"""

from __future__ import annotations

import argparse
import heapq
import itertools
import logging
import os
import random
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from swarm.args import non_negative_float, non_negative_int, share
from swarm.config.validate import ConfigError, check_real

log = logging.getLogger("faults")

ENV_LOSS = "SWARM_INJECT_LOSS"
ENV_DELAY_MS = "SWARM_INJECT_DELAY_MS"
ENV_SEED = "SWARM_INJECT_SEED"
MAX_DELAY_S = 10.0


class FaultConfigError(ConfigError):
    """A bad fault-injection setting; ``field`` names the setting (or its environment
    variable)."""


@dataclass(frozen=True)
class FaultConfig:
    loss_share: float = 0.0  # share of incoming samples dropped, in [0, 1)
    delay_s: float = 0.0  # extra latency of every incoming sample that is kept, s
    seed: int = 0  # seeds the drop pattern

    def __post_init__(self) -> None:
        try:
            check_real("inject loss", self.loss_share, lo=0.0, hi=1.0, hi_open=True)
        except ConfigError as error:
            raise FaultConfigError(error.field, error.reason) from None
        if not 0.0 <= self.delay_s <= MAX_DELAY_S:
            raise FaultConfigError(
                "inject delay",
                f"must be in [0, {MAX_DELAY_S * 1e3:.0f}] ms, got {self.delay_s * 1e3:g} ms",
            )

    @property
    def active(self) -> bool:
        return self.loss_share > 0.0 or self.delay_s > 0.0

    def describe(self) -> str:
        return f"loss {self.loss_share:.0%}, delay {self.delay_s * 1e3:.0f} ms, seed {self.seed}"


def add_fault_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--inject-loss",
        type=share,
        default=None,
        metavar="SHARE",
        help=f"drop this share of incoming samples (fault injection; env {ENV_LOSS})",
    )
    p.add_argument(
        "--inject-delay-ms",
        type=non_negative_float,
        default=None,
        metavar="MS",
        help=f"delay every incoming sample (fault injection; env {ENV_DELAY_MS})",
    )
    p.add_argument(
        "--inject-seed",
        type=non_negative_int,
        default=None,
        help=f"seed of the injected drop pattern (env {ENV_SEED}, default 0)",
    )


def fault_config_from_args(
    args: argparse.Namespace, env: Mapping[str, str] | None = None
) -> FaultConfig:
    """Flags first, then the environment, then no faults; FaultConfigError on a bad value."""
    env = os.environ if env is None else env

    def pick(flag: Any, var: str, kind: type, default: Any) -> Any:
        if flag is not None:
            return flag
        raw = env.get(var, "").strip()
        if not raw:
            return default
        try:
            return kind(raw)
        except ValueError:
            raise FaultConfigError(var, f"{raw!r} is not a number") from None

    return FaultConfig(
        loss_share=pick(args.inject_loss, ENV_LOSS, float, 0.0),
        delay_s=pick(args.inject_delay_ms, ENV_DELAY_MS, float, 0.0) * 1e-3,
        seed=pick(args.inject_seed, ENV_SEED, int, 0),
    )


class FaultInjector:
    """Drops and delays samples on their way to their handlers; thread-safe."""

    def __init__(self, config: FaultConfig) -> None:
        self.config = config
        self.received = 0
        self.dropped = 0
        self._rng = random.Random(config.seed)
        self._cond = threading.Condition()
        self._heap: list[tuple[float, int, Callable[[Any], None], Any]] = []
        self._order = itertools.count()
        self._closed = False
        self._thread: threading.Thread | None = None

    def wrap(self, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        """A callback that hands each sample to ``handler`` — or drops it, or hands it later."""
        delay_s = self.config.delay_s

        def on_sample(sample: Any) -> None:
            with self._cond:
                self.received += 1
                if self._rng.random() < self.config.loss_share:
                    self.dropped += 1
                    return
                if delay_s > 0.0:
                    due = time.monotonic() + delay_s
                    heapq.heappush(self._heap, (due, next(self._order), handler, sample))
                    self._start()
                    self._cond.notify()
                    return
            handler(sample)

        return on_sample

    def _start(self) -> None:  # under the lock
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name="fault-delay", daemon=True)
            self._thread.start()

    def _serve(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (not self._heap or self._heap[0][0] > time.monotonic()):
                    wait = self._heap[0][0] - time.monotonic() if self._heap else None
                    self._cond.wait(wait)
                if self._closed:
                    return
                _, _, handler, sample = heapq.heappop(self._heap)
            try:
                handler(sample)
            except Exception:  # a handler's own bug must not kill the delay line
                log.exception("handler of a delayed sample failed")

    def close(self) -> None:
        """Stop handing out delayed samples (those still waiting are discarded)."""
        with self._cond:
            self._closed = True
            self._heap.clear()
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=1.0)


class SampleBuffer:
    """A bounded buffer that stands in for a Zenoh channel behind an injector: the injector's
    callback appends, the node drains with :meth:`try_recv`; when full the oldest is dropped
    (a ring, as ``zenoh.handlers.RingChannel``)."""

    def __init__(self, capacity: int) -> None:
        self._items: deque[Any] = deque(maxlen=capacity)
        self._lock = threading.Lock()

    def put(self, sample: Any) -> None:
        with self._lock:
            self._items.append(sample)

    def try_recv(self) -> Any:
        with self._lock:
            return self._items.popleft() if self._items else None
