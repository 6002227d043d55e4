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

from swarm.app.launcher import free_tcp_port
from swarm.proc import LOG_LINE, LOG_TIME_FORMAT

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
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
