"""Replay a run folder into rerun: the live dashboard's view, rebuilt from the run record.

``swarm replay RUN_DIR [--save FILE.rrd] [--spawn] [--serve-web]`` reads ``RUN_DIR``'s record and
hands :class:`dashboards.rerun_view.SwarmView` the messages the live dashboard would have
received — same entity paths, same blueprint, same ``sim_time`` and ``tick`` timelines:

* per recorded tick, one :class:`~swarm.messages.Truth`: the pose, the *applied* velocity as
  ``velocity``, the obstacle centres with their radii from the scenario;
* per tick and robot whose command reached the world, one :class:`~swarm.messages.Telemetry`
  built from the record's per-tick fields: the command (v, ω), ``qp_status``, ``qp_us``,
  ``control_us``, ``min_h``;
* every recorded world event, as an :class:`~swarm.messages.Event`.

What the record does not hold, and so a replay does not show: ``z_track``/``z_safe`` (sent as
zeros), ``n_constraints``/``n_active`` (0), the vision estimates (none) and the LIDAR scans
(``world/robots/{id}/scan`` stays empty). Numbers keep the record's float64 precision (live
messages travel as float32). A partial record (the run was killed) is replayed up to its last
complete tick, and the replay says so.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dashboards.cli import add_sink_arguments
from dashboards.node import attach_sinks
from swarm.messages import Event, Telemetry, Truth
from swarm.proc import Exit, add_log_arguments, setup_logging, stop_on_signals
from swarm.record import Record, read_record
from swarm.scenario import parse_scenario

if TYPE_CHECKING:
    import rerun as rr

log = logging.getLogger("replay")
APPLICATION_ID = "safeswarm"  # as the live dashboard (dashboards.node.APPLICATION_ID)
FLUSH_EVERY_SIM_S = 1.0  # rows are sent to the stream once per this much simulated time
FLUSH_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class ReplayResult:
    ticks: int  # Truth frames replayed
    events: int  # events replayed
    partial: bool  # the record did not end cleanly
    message: str  # one line for the user (says so when the record is partial)


def _event_detail(item: dict[str, Any]) -> str:
    detail = item.get("detail")
    if isinstance(detail, str):
        return detail
    extra = {k: v for k, v in item.items() if k not in ("kind", "tick", "t_s", "type", "robot")}
    return ", ".join(f"{k}={v}" for k, v in sorted(extra.items()))


def events_of(record: Record) -> list[Event]:
    """The record's events as messages (those after its last complete tick are dropped)."""
    last = int(record.tick[-1]) if len(record.tick) else -1
    out = []
    for item in record.events:
        tick = int(item.get("tick", 0))
        if tick > last:
            continue
        robot = item.get("robot")
        out.append(
            Event(
                t_s=float(item.get("t_s", 0.0)),
                tick=tick,
                type=str(item.get("type", "event")),
                robot=None if robot is None else int(robot),
                detail=_event_detail(item),
            )
        )
    return out


def messages_of(record: Record) -> Iterator[Truth | Telemetry | Event]:
    """The messages of a record in the order a lockstep run sends them, tick by tick."""
    scenario = parse_scenario(record.scenario, source="record header")
    radii = np.array([o.radius_m for o in scenario.obstacles], dtype=np.float64).reshape(-1, 1)
    mode = scenario.mode
    zeros2 = np.zeros(2)
    no_estimates = np.zeros((0, 3))
    by_tick: dict[int, list[Event]] = {}
    for ev in events_of(record):
        by_tick.setdefault(ev.tick, []).append(ev)
    for k in range(len(record.tick)):
        tick, t_s = int(record.tick[k]), float(record.t_s[k])
        yield Truth(
            t_s=t_s,
            tick=tick,
            pose=record.pose[k],
            velocity=np.nan_to_num(record.applied[k]),
            obstacles=np.hstack([record.obstacles[k], radii]),
        )
        for i in range(record.n_robots):
            v, omega = (float(x) for x in record.cmd[k, i])
            control_us = float(record.control_us[k, i])
            # No command or no telemetry for this tick reached the world: nothing to show.
            if not np.isfinite([v, omega, control_us]).all():
                continue
            qp_us, min_h = float(record.qp_us[k, i]), float(record.min_h[k, i])
            yield Telemetry(
                t_s=t_s,
                tick=tick,
                id=i,
                mode=mode,
                v_mps=v,
                omega_radps=omega,
                qp_status=int(record.qp_status[k, i]),
                qp_us=qp_us if np.isfinite(qp_us) else None,
                control_us=control_us,
                min_h=min_h if np.isfinite(min_h) else None,
                n_constraints=0,
                n_active=0,
                z_track=zeros2,
                z_safe=zeros2,
                estimates=no_estimates,
            )
        yield from by_tick.pop(tick, [])


def replay_record(record: Record, recording: rr.RecordingStream, *, log_static: bool = True) -> Any:
    """Feed ``record`` to a SwarmView on ``recording``; returns the view (blueprint, counts)."""
    from dashboards.rerun_view import SwarmView

    view = SwarmView(record.scenario, recording)
    if log_static:
        view.log_static()
    next_flush = -np.inf
    for msg in messages_of(record):
        if isinstance(msg, Truth):
            if msg.t_s >= next_flush:
                view.flush()
                next_flush = msg.t_s + FLUSH_EVERY_SIM_S
            view.on_truth(msg)
        elif isinstance(msg, Telemetry):
            view.on_telemetry(msg)
        else:
            view.on_event(msg)
    view.flush()
    return view


def _message(record: Record, run_dir: Path) -> str:
    n = len(record.tick)
    if n == 0:
        return f"{run_dir}: the record holds no tick (nothing replayed)"
    last_t = float(record.t_s[-1])
    if record.partial:
        return (
            f"partial record: replayed up to tick {int(record.tick[-1])} (t = {last_t:.2f} s); "
            "the run did not end cleanly"
        )
    return f"replayed {n} ticks (t = 0 … {last_t:.2f} s)"


def replay(run_dir: Path, recording: rr.RecordingStream) -> ReplayResult:
    """Replay ``run_dir`` (a run folder or its record file) to ``recording`` (sinks set up by
    the caller; the blueprint is sent here). Returns the counts and a one-line message."""
    record = read_record(Path(run_dir))
    view = replay_record(record, recording)
    recording.send_blueprint(view.blueprint())
    message = _message(record, Path(run_dir))
    if record.partial:
        log.warning("%s", message)
    else:
        log.info("%s", message)
    return ReplayResult(
        ticks=len(record.tick),
        events=len(events_of(record)),
        partial=record.partial,
        message=message,
    )


# --- command line ----------------------------------------------------------------------------


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    add_log_arguments(p)
    p.add_argument("run_dir", type=Path, help="a run folder (or its record.msgpack)")
    # --serve-web keeps serving until Ctrl-C
    add_sink_arguments(p.add_argument_group("sinks (any combination, at least one)"))


def run_from_args(args: argparse.Namespace) -> int:
    setup_logging("replay", args.log_level)
    if not (args.spawn or args.serve_web or args.save is not None):
        print(
            "error: choose at least one sink: --spawn, --serve-web or --save FILE.rrd",
            file=sys.stderr,
        )
        return Exit.BAD_INPUT
    try:
        record = read_record(args.run_dir)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    try:
        import rerun as rr

        from dashboards.rerun_view import SwarmView
    except ModuleNotFoundError as exc:
        if exc.name != "rerun":
            raise
        print("error: replay needs rerun-sdk: pip install 'safeswarm[dashboards]'", file=sys.stderr)
        return Exit.BAD_INPUT
    rec = rr.RecordingStream(APPLICATION_ID)
    blueprint = SwarmView(record.scenario, rec).blueprint()
    name = f"{record.scenario.get('name', 'run')} (replay of {Path(args.run_dir).name})"
    url = attach_sinks(
        rec,
        blueprint,
        name=name,
        spawn=args.spawn,
        serve_web=args.serve_web,
        save=args.save,
        viewer_port=args.viewer_port,
        grpc_port=args.grpc_port,
        web_port=args.web_port,
        web_host=args.web_host,
        server_memory_limit=args.server_memory_limit,
    )
    rec.send_blueprint(blueprint)
    replay_record(record, rec)
    message = _message(record, Path(args.run_dir))
    print(message, flush=True)
    try:
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    except RuntimeError as exc:
        log.error("the recording's sinks did not take every row: %s", exc)
    if url is not None:
        print(f"replay: open {url} (Ctrl-C to stop serving)", flush=True)
        stop_on_signals().wait()
    rec.disconnect()
    if args.save is not None:
        print(f"recording written to {args.save}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarm replay", description=__doc__.splitlines()[0])
    add_replay_arguments(p)
    return run_from_args(p.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
