"""Helpers for integration tests that start real processes talking real Zenoh on loopback."""

from __future__ import annotations

import datetime
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

import numpy as np

from swarm.app.launcher import free_tcp_port
from swarm.metrics import summarize
from swarm.proc import LOG_LINE, LOG_TIME_FORMAT
from swarm.record import read_record

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
# What two runs that are the same run share exactly (assert_same_as_inprocess).
SAME_RUN_FIELDS = (
    "robots",
    "ticks",
    "collisions",
    "min_separation_m",
    "reached",
    "time_to_goal_s",
    "makespan_s",
    "deadlocks",
    "qp_failures",
)
POLL_S = 0.05  # how often wait_until asks again: well below any timing a test asserts


_T = TypeVar("_T")


def wait_until(
    predicate: Callable[[], _T],
    *,
    timeout_s: float,
    what: str,
    procs: Sequence[Proc] = (),
    poll_s: float = POLL_S,
) -> _T:
    """Ask ``predicate`` every ``poll_s`` until it returns something true, and return that.

    Synchronisation on an observable condition instead of a fixed sleep. AssertionError naming
    ``what`` after ``timeout_s``, or as soon as one of ``procs`` has exited (with the tail of
    its log; of every log on a timeout)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        for p in procs:
            if p.popen.poll() is not None:
                raise AssertionError(
                    f"{p.name} exited ({p.popen.returncode}) while waiting for {what}:\n"
                    f"{p.log()[-3000:]}"
                )
        if time.monotonic() > deadline:
            logs = "".join(f"\n--- {p.name}\n{p.log()[-2000:]}" for p in procs)
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}{logs}")
        time.sleep(poll_s)


def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


class Proc:
    """``python ARGS`` in its own session, logging to ``log_dir/NAME.log``; ``env`` (default
    :data:`ENV`) and ``cwd`` (default: this process's) as for :class:`subprocess.Popen`;
    ``prefix`` runs it under a wrapper that execs it (``ip netns exec NS``), so that the pid and
    the signals are still Python's."""

    def __init__(
        self,
        name: str,
        args: list[str],
        log_dir: Path,
        *,
        env: Mapping[str, str] | None = None,
        cwd: Path | None = None,
        prefix: Sequence[str] = (),
    ) -> None:
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self._log = self.log_path.open("wb")
        self.popen = subprocess.Popen(
            [*prefix, sys.executable, *args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=ENV if env is None else dict(env),
            cwd=cwd,
            start_new_session=True,
        )

    def log(self) -> str:
        if not self._log.closed:  # readable after stop(), too
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait_log(self, text: str, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while text not in self.log():
            if self.popen.poll() is not None and text not in self.log():
                raise AssertionError(
                    f"{self.name} exited ({self.popen.returncode}) before "
                    f"logging {text!r}:\n{self.log()[-3000:]}"
                )
            if time.monotonic() > deadline:
                raise AssertionError(f"{self.name} did not log {text!r}:\n{self.log()[-3000:]}")
            time.sleep(0.05)

    def log_times(self, pattern: str) -> list[float]:
        """UNIX wall times of the log lines matching the regular expression ``pattern``, read
        from their logging timestamps (millisecond resolution), in log order."""
        found = re.compile(pattern)
        out = []
        for line in self.log().splitlines():
            stamp = LOG_LINE.match(line)
            if stamp and found.search(line):
                when = datetime.datetime.strptime(stamp["time"], LOG_TIME_FORMAT)
                out.append(when.timestamp())  # naive local time, as logging wrote it
        return out

    def signal(self, sig: int) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)

    def stop(self, timeout_s: float = 5.0) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            self.popen.send_signal(signal.SIGCONT)  # a frozen (SIGSTOP) process, too
            try:
                self.popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        self._log.close()
        return self.popen.returncode


@contextmanager
def processes(log_dir: Path) -> Iterator[list[Proc]]:
    """Every Proc appended to the yielded list is stopped (SIGTERM, then SIGKILL) on exit."""
    procs: list[Proc] = []
    try:
        yield procs
    finally:
        for p in reversed(procs):
            p.stop()


def swarm_cli(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    """``python -m swarm ARGS`` as a user runs it, asserted to exit 0 (stderr on failure)."""
    r = subprocess.run(
        [sys.executable, "-m", "swarm", *args],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=timeout_s,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return r


def tls_args(pki: Path, name: str) -> list[str]:
    """``--tls-ca/--tls-cert/--tls-key`` for certificate ``name`` of ``swarm certs --out pki``."""
    return [
        "--tls-ca", str(pki / "ca.pem"),
        "--tls-cert", str(pki / f"{name}.pem"),
        "--tls-key", str(pki / f"{name}.key"),
    ]  # fmt: skip


def assert_same_run(run_dir: Path, other_dir: Path) -> None:
    """The two recorded lockstep runs are the same run: poses and commands to 1e-9, the same
    summary (:data:`SAME_RUN_FIELDS`)."""
    a, b = read_record(run_dir), read_record(other_dir)
    sa, sb = summarize(a), summarize(b)
    # A lockstep run stops reproducing where an agent gave up waiting for a Peer: say so.
    why = f"peer_waits {sa.get('peer_waits')}, counters {sa.get('counters')}"
    assert a.pose.shape == b.pose.shape, why
    np.testing.assert_allclose(a.pose, b.pose, rtol=0, atol=1e-9, err_msg=why)
    np.testing.assert_allclose(a.cmd, b.cmd, rtol=0, atol=1e-9, err_msg=why)
    for k in SAME_RUN_FIELDS:
        assert np.array_equal(np.array(sa[k], float), np.array(sb[k], float), equal_nan=True), k


def assert_same_as_inprocess(run_dir: Path, scenario: str, out: Path, *args: str) -> None:
    """The lockstep run recorded in ``run_dir`` equals ``swarm run SCENARIO --transport
    inprocess ARGS`` (into ``out``): :func:`assert_same_run`."""
    swarm_cli("run", scenario, "--transport", "inprocess", "--quiet", "--out", str(out), *args)
    assert_same_run(run_dir, out)
