"""The injection layer itself (swarm/faults.py): seeded loss, delay in order, configuration."""

from __future__ import annotations

import argparse
import threading
import time

import pytest

from swarm.faults import (
    ENV_DELAY_MS,
    ENV_LOSS,
    ENV_SEED,
    FaultConfig,
    FaultConfigError,
    FaultInjector,
    SampleBuffer,
    add_fault_arguments,
    fault_config_from_args,
)


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_fault_arguments(p)
    return p.parse_args(argv)


def test_loss_is_seeded_and_close_to_its_share() -> None:
    def dropped(seed: int) -> list[int]:
        kept: list[int] = []
        inject = FaultInjector(FaultConfig(loss_share=0.3, seed=seed))
        on_sample = inject.wrap(kept.append)
        for i in range(10_000):
            on_sample(i)
        assert inject.received == 10_000 and inject.dropped == 10_000 - len(kept)
        return kept

    a, b = dropped(1), dropped(1)
    assert a == b  # the same seed drops the same samples
    assert a != dropped(2)
    assert abs((10_000 - len(a)) / 10_000 - 0.3) < 0.02


def test_delay_holds_every_sample_and_keeps_their_order() -> None:
    got: list[tuple[int, float]] = []
    done = threading.Event()
    inject = FaultInjector(FaultConfig(delay_s=0.05))

    def handler(i: int) -> None:
        got.append((i, time.monotonic()))
        if i == 19:
            done.set()

    on_sample = inject.wrap(handler)
    sent = []
    for i in range(20):
        sent.append(time.monotonic())
        on_sample(i)
        time.sleep(0.002)
    assert done.wait(2.0)
    inject.close()
    assert [i for i, _ in got] == list(range(20))
    late = [t - sent[i] for i, t in got]
    assert min(late) >= 0.05 and max(late) < 0.05 + 0.1  # never early; late by scheduling only


def test_no_faults_is_a_pass_through() -> None:
    assert not FaultConfig().active
    got: list[int] = []
    FaultInjector(FaultConfig()).wrap(got.append)(1)
    assert got == [1]  # at once, in the caller's thread
    buffer = SampleBuffer(2)
    for i in range(3):
        buffer.put(i)
    assert [buffer.try_recv() for _ in range(3)] == [1, 2, None]  # a ring: full drops the oldest


def test_flags_win_over_the_environment() -> None:
    env = {ENV_LOSS: "0.3", ENV_DELAY_MS: "50", ENV_SEED: "7"}
    assert fault_config_from_args(_args(), env) == FaultConfig(0.3, 0.05, 7)
    assert fault_config_from_args(_args("--inject-loss", "0.1"), env) == FaultConfig(0.1, 0.05, 7)
    assert fault_config_from_args(_args(), {}) == FaultConfig()


@pytest.mark.parametrize(
    ("env", "message"),
    [
        ({ENV_LOSS: "1.0"}, "inject loss"),
        ({ENV_DELAY_MS: "-5"}, "inject delay"),
        ({ENV_LOSS: "lots"}, ENV_LOSS),
    ],
)
def test_bad_values_are_rejected_by_name(env: dict[str, str], message: str) -> None:
    with pytest.raises(FaultConfigError, match=message):
        fault_config_from_args(_args(), env)


@pytest.mark.parametrize("argv", [["--inject-loss", "1.0"], ["--inject-delay-ms=-5"]])
def test_bad_flags_are_argument_errors(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:  # the flag's bounded type (swarm.args)
        _args(*argv)
    assert exc.value.code == 2
