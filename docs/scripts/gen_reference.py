"""Reference pages generated from the code, so that they cannot drift from it.

* ``reference/cli.md``      every command and flag, walked from ``swarm.app.cli.build_parser()``
* ``reference/wire.md``     every key expression of ``swarm.keys.Keys`` and every field of every
                            message dataclass in ``swarm.messages``
* ``reference/summary.md``  every key ``swarm.metrics.summarize`` returns (read from its source)
* ``reference/code/*.md``   the source files the theory pages link to, as they are
* the field tables of the scenario guide, from the dataclasses of ``swarm.scenario`` and
  ``swarm.config`` (:func:`scenario_fields`, put in place of the marker
  ``<!-- generated: scenario-fields -->`` by ``docs/scripts/hooks.py``)

``docs/scripts/hooks.py`` (listed under ``hooks:`` in ``mkdocs.yml``) calls these at every
build, so the site always shows the code as it is; nothing generated is committed. To look at
the generated Markdown without building the site::

    .venv/bin/python docs/scripts/gen_reference.py --out /tmp/safeswarm-reference

Where the code holds names but not their meaning (which process publishes a key, what a summary
field measures), the meaning is written here, and generation fails when the code has a name
this file does not describe, or describes a name the code no longer has.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import html
import inspect
import math
import re
import sys
import textwrap
import typing
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import swarm.config.baselines as baseline_config
import swarm.config.control as control_config
import swarm.config.perception as perception_config
import swarm.config.realism as realism_config
import swarm.interest as interest
import swarm.keys as keys_module
import swarm.messages as messages
import swarm.metrics as metrics
import swarm.scenario as scenario_module
from swarm.app.cli import build_parser
from swarm.counters import COUNTERS, DROPPED
from swarm.modes import MODE_NAMES
from swarm.proc import EXIT_MEANING

REPO = Path(__file__).resolve().parents[2]
SCENARIO_MARKER = "<!-- generated: scenario-fields -->"


class ReferenceError(RuntimeError):
    """The code has something this generator cannot document (the message says what)."""


# ------------------------------------------------------------------------------------------
# Markdown helpers
# ------------------------------------------------------------------------------------------


def md_text(text: str) -> str:
    """Plain text safe inside Markdown (and in a table cell): no tags, no emphasis, no pipes."""
    out = html.escape(re.sub(r"\s+", " ", text), quote=False)
    return re.sub(r"([\\`*_\[\]|])", r"\\\1", out)


def md_doc(text: str) -> str:
    """A docstring or comment as Markdown: ``literal`` spans become code, the rest plain text."""
    parts = re.split(r"``(.+?)``", " ".join(text.split()))
    return "".join(md_code(p) if i % 2 else md_text(p) for i, p in enumerate(parts))


def md_code(text: str) -> str:
    """Inline code; a pipe would still end a table cell, so it is written as an entity."""
    if "|" in text:
        return "<code>" + html.escape(text).replace("|", "&#124;") + "</code>"
    return f"`{text}`"


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell or " " for cell in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def generated_note(source: str) -> str:
    return (
        f'!!! note "Generated"\n    This page is generated from {source} at every build '
        "(`docs/scripts/gen_reference.py`); it cannot drift from the code.\n"
    )


# ------------------------------------------------------------------------------------------
# Comments of dataclass fields (the project documents fields with trailing comments)
# ------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FieldDoc:
    section: str  # the last "# --- section ---" comment above the field ("" if none)
    text: str  # the field's own comments: the lines right above it and the trailing one


def field_docs(cls: type) -> dict[str, FieldDoc]:
    """Comments of the annotated fields of a class, read from its source."""
    source = textwrap.dedent(inspect.getsource(cls))
    lines = source.splitlines()
    tree = ast.parse(source)
    node = tree.body[0]
    if not isinstance(node, ast.ClassDef):
        raise ReferenceError(f"{cls.__name__}: not a class definition")
    docs: dict[str, FieldDoc] = {}
    section = ""
    previous_end = node.body[0].lineno - 1 if node.body else 0
    for item in node.body:
        if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            name = item.target.id
        elif (
            isinstance(item, ast.Assign)
            and len(item.targets) == 1
            and isinstance(item.targets[0], ast.Name)
        ):
            name = item.targets[0].id  # an enum member
        else:
            previous_end = item.end_lineno or item.lineno
            continue
        above: list[str] = []
        for raw in lines[previous_end : item.lineno - 1]:
            stripped = raw.strip()
            if stripped.startswith("# ---"):
                section = stripped.strip("#- ").strip()
                above = []
            elif stripped.startswith("#"):
                above.append(stripped.lstrip("#").strip())
            else:
                above = []
        trailing = ""
        last = lines[(item.end_lineno or item.lineno) - 1]
        if "#" in last:
            trailing = last.split("#", 1)[1].strip()
        text = " ".join([*above, trailing]).strip()
        docs[name] = FieldDoc(section=section, text=text)
        previous_end = item.end_lineno or item.lineno
    return docs


# Meanings of fields whose definition carries no comment (or a comment written for the code's
# readers rather than for a scenario's author). Keys: dotted scenario paths, or Message.field.
FIELD_NOTES: dict[str, str] = {
    "mode": "the controller every robot runs: tracking (no safety filter), state (CBF-QP on "
    "the neighbours' Peer messages), vision (CBF-QP on the robot's own scan), brake (braking "
    "CBF on u, the lab's hardware controller); any other mode listed is a baseline from the "
    "literature, for comparison",
    "robots[].start.x_m": "start position, x (world frame)",
    "robots[].start.y_m": "start position, y (world frame)",
    "robots[].goal.x_m": "goal position, x",
    "robots[].goal.y_m": "goal position, y",
    "layout.area_min_m": "random: lower-left corner of the box in which starts and goals are "
    "drawn (uniformly, from seed)",
    "layout.area_max_m": "random: upper-right corner of that box",
    "layout.min_spacing_m": "random: smallest distance between two starts, and between two "
    "goals; must be ≥ 2·robot.radius_m",
    "obstacles[].radius_m": "radius of the disc",
    "obstacles[].waypoints_m": "moving obstacle: the polyline it walks, ≥ 2 points [x, y]",
    "arena.min_m": "lower-left corner [x, y] of the walls",
    "arena.max_m": "upper-right corner [x, y] of the walls",
    "t_s": "sim time (robot time on hardware) the message belongs to",
    "tick": "world tick the message belongs to (hardware: the control period of its stamp)",
    "Odom.x_m": "position x, world frame",
    "Odom.y_m": "position y, world frame",
    "Odom.theta_rad": "heading, counter-clockwise from world x",
    "Odom.v_mps": "forward speed (body x)",
    "Odom.omega_radps": "turn rate, counter-clockwise positive",
    "Cmd.v_mps": "commanded forward speed (body x)",
    "Cmd.omega_radps": "commanded turn rate, counter-clockwise positive",
    "Scan.angle_min_rad": "angle of beam 0 in the body frame (0 = straight ahead)",
    "Scan.angle_increment_rad": "angle between beams: beam i is at angle_min + i·increment",
    "Scan.range_min_m": "returns closer than this are not returns",
    "Scan.range_max_m": "no return beyond this",
    "Scan.ranges_m": "one range per beam; inf = no return",
    "Peer.id": "the sending robot's id",
    "Peer.x_m": "position x, world frame",
    "Peer.y_m": "position y, world frame",
    "Peer.vx_mps": "velocity, world frame",
    "Peer.vy_mps": "velocity, world frame",
    "Peer.ax_mps2": "the acceleration z its controller applied, world frame",
    "Peer.ay_mps2": "the acceleration z its controller applied, world frame",
    "Peer.radius_m": "the robot's radius",
    "Telemetry.id": "the robot's id",
    "Telemetry.mode": "controller mode",
    "Telemetry.v_mps": "the forward speed commanded",
    "Telemetry.omega_radps": "the turn rate commanded",
    "JoinRequest.rejoin": "true: the agent already drives want_id (its liveliness token is up) "
    "and asks a restarted world for the assignment again",
    "Telemetry.control_us": "compute time of the control step",
    "Telemetry.min_h": "smallest barrier value among the QP's rows; nil when none",
    "Telemetry.n_constraints": "barrier rows in the QP",
    "Telemetry.n_active": "barrier rows holding with equality at the solution",
    "Telemetry.qp_us": "QP call time; nil when no QP ran",
    "Clock.realtime": "true: wall-clock ticks; false: lockstep",
    "Event.type": "what happened (join, leave, watchdog_stop, collision, ...)",
    "Event.detail": "free text",
    "JoinRequest.want_id": "a robot id, or nil for any free robot",
    "JoinRequest.name": "the agent's name, for the world's log",
    "Assignment.ok": "false: refused (error says why)",
    "Assignment.id": "the robot the agent drives",
    "Assignment.error": "why the join was refused (empty when ok)",
    "JoinRequest.token": "on a rejoin: the claim token of the agent's last Assignment",
    "Assignment.token": "the claim token of this grant (32 hex digits): the agent sends it as "
    "the Zenoh attachment of every Cmd, and the world or adapter obeys a robot's commands only "
    "with it; empty when refused",
}


def note_of(key: str, comment: str) -> str:
    """The meaning of a field: a note above wins, then the field's comment, then a note for
    its bare name (``t_s``, ``tick``)."""
    if key in FIELD_NOTES:
        return FIELD_NOTES[key]
    return comment or FIELD_NOTES.get(key.rsplit(".", 1)[-1], "")


# ------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            # argparse writes a literal "%" in help as "%%"
            helps = {a.dest: (a.help or "").replace("%%", "%") for a in action._choices_actions}
            for name, sub in action.choices.items():
                out.append((name, helps.get(name, ""), sub))
    return out


def walk_parser(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ("swarm",)
) -> Iterator[tuple[tuple[str, ...], str, argparse.ArgumentParser]]:
    """(command path, help, parser) of the parser and every sub-command, depth first."""
    yield path, parser.description or "", parser
    for name, help_text, sub in _subcommands(parser):
        for sub_path, sub_help, sub_parser in walk_parser(sub, (*path, name)):
            yield sub_path, help_text if sub_path == (*path, name) else sub_help, sub_parser


def _help_of(action: argparse.Action, prog: str) -> str:
    if action.help == argparse.SUPPRESS:  # hidden from --help: an older spelling kept working
        return "the same as the positional argument (older spelling, still accepted)"
    text = action.help or ""
    if "%" in text:
        params = {k: v for k, v in vars(action).items() if v is not argparse.SUPPRESS}
        params["prog"] = prog
        for key in ("choices",):
            if params.get(key) is not None:
                params[key] = ", ".join(map(str, params[key]))
        text = text % params
    return text


def _default_of(action: argparse.Action) -> str:
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
        return "off" if action.default is False else "on"
    if action.default is None or action.default is argparse.SUPPRESS:
        return "—"
    if isinstance(action, argparse._AppendAction) and not action.default:
        return "—"
    return md_code(str(action.default))


def _value_of(action: argparse.Action) -> str:
    if action.nargs == 0:
        return "—"
    if action.choices is not None:
        return " \\| ".join(md_code(str(c)) for c in action.choices)
    if action.metavar is not None:
        return md_code(str(action.metavar))
    kind = getattr(action.type, "__name__", None)
    word = {"int": "INT", "float": "FLOAT", "Path": "PATH"}.get(str(kind), action.dest.upper())
    repeat = " (repeatable)" if isinstance(action, argparse._AppendAction) else ""
    return md_code(word) + repeat


def cli_reference() -> str:
    parser = build_parser()
    out = [
        "# CLI reference\n",
        generated_note("`swarm.app.cli.build_parser()`"),
        "Every command is `swarm COMMAND ...`; every node is also runnable as "
        "`python -m world`, `python -m agent`, `python -m hw_adapter`.\n",
        "Exit status: " + ", ".join(f"{int(c)} {m}" for c, m in EXIT_MEANING.items()) + ".\n",
    ]
    commands = list(walk_parser(parser))
    out.append("| command | what it does |\n|---|---|")
    for path, help_text, sub in commands[1:]:
        if _subcommands(sub):
            continue
        anchor = "-".join(path)
        out.append(f"| [{md_code(' '.join(path))}](#{anchor}) | {md_text(help_text)} |")
    out.append("")
    for path, help_text, sub in commands[1:]:
        name = " ".join(path)
        out.append(f"## `{name}` {{#{'-'.join(path)}}}\n")
        if help_text:
            out.append(md_text(help_text[0].upper() + help_text[1:]) + ".\n")
        usage = " ".join(sub.format_usage().split())
        usage = usage.removeprefix("usage: ")
        out.append(f"```text\n{usage}\n```\n")
        if _subcommands(sub):
            subs = ", ".join(
                f"[{md_code(f'{name} {n}')}](#{'-'.join((*path, n))})"
                for n, _, _ in _subcommands(sub)
            )
            out.append(f"Sub-commands: {subs}.\n")
            continue
        rows = []
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            if action.option_strings:
                flag = ", ".join(md_code(s) for s in action.option_strings)
            else:
                flag = md_code(str(action.metavar or action.dest)) + " (positional)"
            rows.append(
                [flag, _value_of(action), _default_of(action), md_text(_help_of(action, name))]
            )
        if rows:
            out.append(table(["argument", "value", "default", "meaning"], rows))
    return "\n".join(out)


def cli_flags() -> dict[str, list[str]]:
    """Every command path (``swarm run``) and its option strings, for the tests."""
    return {
        " ".join(path): [s for a in sub._actions for s in a.option_strings]
        for path, _, sub in walk_parser(build_parser())
    }


# ------------------------------------------------------------------------------------------
# Wire contract
# ------------------------------------------------------------------------------------------

# Who writes and who reads each key (DESIGN.md, "Key expressions"), and what travels on it.
WIRE_ROUTES: dict[str, tuple[str, str, str]] = {
    "{ns}/robot/{id}/scan": ("world, hw_adapter", "agent (its own), dashboard", "Scan"),
    "{ns}/robot/{id}/odom": ("world, hw_adapter", "agent (its own)", "Odom"),
    "{ns}/robot/{id}/cmd_vel": ("agent", "world, hw_adapter", "Cmd"),
    "{ns}/peer/{cx}/{cy}/{id}": (
        "agent (modes that send Peers), in the cell it stands in",
        "the agents whose cells are near (modes that read Peers)",
        "Peer",
    ),
    "{ns}/robot/{id}/telemetry": ("agent", "dashboard", "Telemetry"),
    "{ns}/world/truth": ("world", "dashboard (never an agent)", "Truth"),
    "{ns}/world/clock": ("world", "everyone", "Clock"),
    "{ns}/world/events": ("world", "everyone", "Event"),
    "{ns}/world/join": (
        "queryable served by the world (or hw_adapter --scenario)",
        "agent (query)",
        "JoinRequest → Assignment",
    ),
    "{ns}/alive/world/{id}": ("world (liveliness token)", "agents, dashboard", "—"),
    "{ns}/alive/agent/{id}": ("agent (liveliness token)", "world", "—"),
    "{ns}/alive/hw/{id}": ("hw_adapter (liveliness token)", "—", "—"),
    "{ns}/alive/dashboard/{id}": ("dashboard (liveliness token)", "—", "—"),
}


def key_patterns() -> list[str]:
    """Every key expression :class:`swarm.keys.Keys` builds, with ``{ns}`` and ``{id}``."""
    keys = keys_module.Keys()
    prefix = keys.ns + "/"
    found: list[str] = []
    for name, member in inspect.getmembers(keys_module.Keys):
        # Not keys of their own: the robot's topics, parsers, and the wildcards over Peer cells.
        skip = ("robot", "robot_id_of", "cell_of", "alive", "peer_cell", "peers", "peers_of")
        if name.startswith("_") or name in skip:
            continue
        if isinstance(member, property):
            found.append(getattr(keys, name))
        elif inspect.isfunction(member):
            params = list(inspect.signature(member).parameters)
            if params == ["self", "robot_id"]:
                found.append(getattr(keys, name)("{id}"))
            elif params == ["self", "robot_id", "cell"]:
                found.append(getattr(keys, name)("{id}", ("{cx}", "{cy}")))
    found += [keys.alive(role, "{id}") for role in keys_module.ROLES]
    patterns = ["{ns}/" + k.removeprefix(prefix) for k in found]
    order = {k: i for i, k in enumerate(WIRE_ROUTES)}
    return sorted(patterns, key=lambda k: order.get(k, len(order)))


def peer_cells() -> str:
    """How a Peer's cell is computed (swarm.interest), with the default scenario's numbers."""
    control = control_config.ControlConfig()
    v_max_mps = scenario_module.RobotSpec().v_max_mps
    grid = interest.CellGrid.of(control, v_max_mps=v_max_mps)
    return (
        "## Peer cells\n\n"
        "A Peer travels on the key of the cell of the plane its robot stands in: "
        "`(cx, cy) = (⌊x_m / cell_m⌋, ⌊y_m / cell_m⌋)`, the Peer's own `x_m`, `y_m` (a Peer on "
        "another cell's key is dropped as implausible). Every agent of a scenario derives "
        "`cell_m` from it: the interaction radius "
        "`control.sensing_radius_m + 2 · robot.v_max_mps · control.peer_timeout_s + "
        f"{interest.INTEREST_MARGIN_M:g} m`, plus a hysteresis of {interest.HYSTERESIS_M:g} m "
        f"({grid.cell_m:.3f} m for the defaults). An agent subscribes to "
        "`{ns}/peer/{cx}/{cy}/*` for every cell within the interaction radius of its robot "
        "(its own and adjacent ones: nine at most) and moves them as it crosses a border; a "
        "reader of every Peer (a dashboard) subscribes to `{ns}/peer/*/*/*`. Why this changes "
        "no command: [spatial interest](../theory/interest.md).\n"
    )


def message_classes() -> list[type[messages.Message]]:
    classes = [
        obj
        for _, obj in inspect.getmembers(messages, inspect.isclass)
        if issubclass(obj, messages.Message)
        and obj is not messages.Message
        and obj.__module__ == messages.__name__
    ]
    return sorted(classes, key=lambda c: inspect.getsourcelines(c)[1])


def _wire_type(f: dataclasses.Field[Any]) -> str:
    ann = str(f.type)
    if ann == "np.ndarray":
        cols = int(f.metadata.get("cols", 0))
        shape = "a vector" if cols == 0 else f"rows of {cols}"
        inf = ", inf allowed" if f.metadata.get("inf_ok", False) else ""
        return f"bytes: float32 little-endian, {shape}{inf}"
    return {
        "float": "float (finite)",
        "float | None": "float or nil",
        "int": "int in [0, 2⁶³)",
        "int | None": "int or nil",
        "str": "string",
        "bool": "bool",
        "dict": "map",
    }.get(ann, ann)


def wire_reference() -> str:
    patterns = key_patterns()
    undocumented = [k for k in patterns if k not in WIRE_ROUTES]
    stale = [k for k in WIRE_ROUTES if k not in patterns]
    if undocumented or stale:
        raise ReferenceError(
            f"docs/scripts/gen_reference.py WIRE_ROUTES: keys without a description "
            f"{undocumented}, described keys swarm.keys no longer builds {stale}"
        )
    classes = message_classes()
    names = {c.__name__ for c in classes}
    out = [
        "# Wire contract\n",
        generated_note("`swarm.keys.Keys` and the message dataclasses of `swarm.messages`"),
        "Everything between processes travels over Eclipse Zenoh as msgpack maps. The namespace "
        "`{ns}` is `swarm` unless `--namespace` says otherwise; robot ids are `0 … N−1`. "
        "No key string is typed anywhere but `swarm/keys.py` "
        "([source](code/swarm.keys.md)).\n",
        "## Key expressions\n",
    ]
    rows = []
    for key in patterns:
        writer, reader, payload = WIRE_ROUTES[key]
        shown = " → ".join(
            f"[{md_code(p)}](#{p.lower()})" if p in names else md_code(p) if p != "—" else "—"
            for p in payload.split(" → ")
        )
        rows.append([md_code(key), md_text(writer), md_text(reader), shown])
    out.append(table(["key expression", "written by", "read by", "payload"], rows))
    out.append(peer_cells())
    out.append(
        "## Messages\n\n"
        f"Every message is a msgpack map with an integer `schema` (today "
        f"{messages.SCHEMA}) and the fields below. Numeric arrays travel as raw little-endian "
        "float32 bytes, never as lists. A decoder validates types, shapes and finiteness and "
        "drops a bad message (counted and logged once per key per second); it never crashes a "
        "process and never moves a robot. The four messages that cross to hardware — `Odom`, "
        "`Scan`, `Cmd`, `Peer` — have fixed fields, so that any Zenoh client can drive or read "
        "a robot; their meanings follow the ROS 2 messages they mirror. A field with a default "
        "may be left out (an older sender) and then decodes to it. A robot obeys a `Cmd` only "
        "when its Zenoh attachment is the claim token of the robot's `Assignment`.\n"
    )
    for cls in classes:
        out.append(f"### {cls.__name__}\n")
        doc = inspect.getdoc(cls) or ""
        if doc and not doc.startswith(cls.__name__ + "("):
            out.append(md_doc(doc) + "\n")
        comments = field_docs(cls)
        rows = [[md_code("schema"), f"int, = {messages.SCHEMA}", "message schema version"]]
        for f in dataclasses.fields(typing.cast(Any, cls)):
            default = ""
            if f.default is not dataclasses.MISSING:
                default = f" (optional, default {md_code(repr(f.default))})"
            note = note_of(f"{cls.__name__}.{f.name}", comments.get(f.name, FieldDoc("", "")).text)
            rows.append([md_code(f.name), md_text(_wire_type(f)) + default, md_doc(note)])
        out.append(table(["field", "type on the wire", "meaning"], rows))
    out.append("### QpStatus\n\nThe `qp_status` codes of `Telemetry` and of the run record.\n")
    status_doc = field_docs(messages.QpStatus)
    rows = []
    for member in messages.QpStatus:
        text = status_doc[member.name].text if member.name in status_doc else ""
        rows.append([md_code(str(int(member))), md_code(member.name), md_text(text)])
    out.append(table(["code", "name", "meaning"], rows))
    return "\n".join(out)


# ------------------------------------------------------------------------------------------
# summary.json
# ------------------------------------------------------------------------------------------

SUMMARY_FIELDS: dict[str, str] = {
    "scenario": "scenario name",
    "mode": f"controller mode ({', '.join(MODE_NAMES)})",
    "transport": "zenoh (processes over Zenoh) or inprocess",
    "robots": "number of robots",
    "seed": "the scenario's seed (random layout, lidar noise and dropouts)",
    "sim_time_s": "simulated time of the last recorded tick (s); a run ends early once every "
    "robot has been at its goal and at rest for 1 s",
    "wall_time_s": "wall-clock time of the run (s)",
    "ticks": "world ticks recorded",
    "collisions": "robot pairs that ever overlapped (centre distance < 2 r)",
    "min_separation_m": "smallest centre distance over all pairs and ticks (m); null for one robot",
    "obstacle_contacts": "robot–obstacle and robot–wall pairs that ever touched",
    "min_obstacle_clearance_m": "smallest surface-to-surface distance to any obstacle or wall "
    "(m, negative = overlap); null without obstacles and walls",
    "reached": "robots within goal.tolerance_m of their goal at the last tick",
    "time_to_goal_s": "per robot: the time from which it stayed within tolerance of its goal "
    "(s); null where not reached",
    "makespan_s": "the largest time_to_goal_s (s); null unless every robot reached",
    "deadlocks": "robots not at their goal whose centre moved less than 2 cm over the last "
    "goal.deadlock_window_s",
    "max_speed_mps": "largest |v| a robot moved at: the command as the base applied it, "
    "clamped to robot.v_max_mps (m/s)",
    "max_omega_radps": "largest |ω| a robot turned at, as applied (rad/s)",
    "limit_violations": "robot-ticks that moved beyond robot.v_max_mps or robot.omega_max_radps "
    "(the simulated base clamps: 0 unless the world's dynamics let a robot exceed them); "
    "commands beyond the limits are commanded_excess",
    "max_commanded_speed_mps": "largest |v| any agent asked for, before the clamp (m/s)",
    "max_commanded_omega_radps": "largest |ω| any agent asked for, before the clamp (rad/s)",
    "control_step_us": "agent compute per tick, measured inside the agent: {p50, p99, max} (µs)",
    "qp_solve_us": "CasADi QP call time: {p50, p99} (µs)",
    "qp_failures": "ticks whose QP was infeasible or failed, as the record shows them (each "
    "applied the braking fallback)",
    "dropped_messages": "messages some process of the run received and did not act on: the sum "
    "of " + ", ".join(DROPPED) + " (over the world and every agent)",
    "counters": "per process: {world: {name: count}, agents: {robot id: {name: count}}}, with "
    "every counter name; an agent's are the latest its telemetry reported (they stay after it "
    "left or died; a restarted agent's add to its predecessor's); the top-level counter keys "
    "are their totals",
    "e2e_latency_us": "Zenoh runs: odometry published → its cmd_vel received at the world, "
    "{p50, p99, samples} (µs); null in process",
    "late_commands": "Zenoh runs: commands applied at a tick they were not stamped for (realtime "
    "only; 0 in lockstep); null in process",
    "late_command_share": "late_commands as a share of all commands; null when not measured",
    "partial": "true when the record was cut short (crash, kill): the summary covers its prefix",
    "min_barrier_h": "smallest barrier value any agent reported (m² for pairs); null when no "
    "barrier ran",
}


def summary_keys() -> list[str]:
    """The keys of the dict literal ``swarm.metrics.summarize`` returns, in order; a
    ``**helper(...)`` entry contributes the keys of the dict literal that helper returns."""
    keys = _returned_keys(metrics.summarize)
    if not keys:
        raise ReferenceError("swarm.metrics.summarize: no `return {...}` dict literal found")
    return keys


def _returned_keys(function: Any) -> list[str]:
    tree = ast.parse(inspect.getsource(function))
    found: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Return) and isinstance(node.value, ast.DictComp):
            # ``{name: … for name in TABLE}`` over a table of swarm.metrics: the table's keys
            source = node.value.generators[0].iter
            if isinstance(source, ast.Name) and isinstance(
                getattr(metrics, source.id, None), Mapping
            ):
                found = [str(k) for k in getattr(metrics, source.id)]
            continue
        if not (isinstance(node, ast.Return) and isinstance(node.value, ast.Dict)):
            continue
        found = []
        for key, value in zip(node.value.keys, node.value.values, strict=True):
            if isinstance(value, ast.NamedExpr):  # ``**(totals := helper(...))``
                value = value.value
            if isinstance(key, ast.Constant) and isinstance(key.value, str):
                found.append(key.value)
            elif (
                key is None
                and isinstance(value, ast.Call)
                and isinstance(value.func, ast.Name)
                and hasattr(metrics, value.func.id)
            ):
                found += _returned_keys(getattr(metrics, value.func.id))
    return found


def summary_reference() -> str:
    keys = summary_keys()
    counted = [k for k in keys if k in COUNTERS]
    undocumented = [k for k in keys if k not in SUMMARY_FIELDS and k not in COUNTERS]
    stale = [k for k in SUMMARY_FIELDS if k not in keys or k in COUNTERS]
    if undocumented or stale or counted != list(COUNTERS):
        raise ReferenceError(
            f"docs/scripts/gen_reference.py SUMMARY_FIELDS: keys without a description "
            f"{undocumented}, described keys summarize() no longer returns (or that are "
            f"counters, described in swarm.counters.COUNTERS) {stale}; counter totals "
            f"{counted} (expected every name of COUNTERS)"
        )
    described = {
        **SUMMARY_FIELDS,
        **{
            name: f"total over the world and every agent: {what}" for name, what in COUNTERS.items()
        },
    }
    rows = [[md_code(k), md_text(described[k])] for k in keys]
    return "\n".join(
        [
            "# `summary.json`\n",
            generated_note("the keys `swarm.metrics.summarize` returns"),
            "Every run folder has a `summary.json` (also the table `swarm run` prints and "
            "`report.md`). It is computed from the world's record — ground truth — never from "
            "what an agent believed. Every float is finite or `null`. Distances are between "
            "robot centres; robots are discs of radius r = `robot.radius_m`. "
            "`swarm report RUN_DIR` writes it again from the record. "
            'Counters (the keys whose meaning begins "total over") are named in '
            "`swarm.counters.COUNTERS`: each process counts what it dropped, refused or braked "
            "for, logs the first of each at WARNING, and the world's record ends with its own "
            "and every agent's counts. "
            "Code: [swarm/metrics.py](code/swarm.metrics.md).\n",
            table(["field", "meaning"], rows),
        ]
    )


# ------------------------------------------------------------------------------------------
# Scenario fields
# ------------------------------------------------------------------------------------------

UNIT_SUFFIXES = (
    ("_per_s2", "1/s²"),
    ("_per_s", "1/s"),
    ("_mps2", "m/s²"),
    ("_radps", "rad/s"),
    ("_mps", "m/s"),
    ("_rad", "rad"),
    ("_hz", "Hz"),
    ("_m", "m"),
    ("_s", "s"),
)

_VALIDATORS = {
    "real_field",
    "integer_field",
    "string_field",
    "point_field",
    "bool_field",
    "box_fields",
}


def unit_of(name: str) -> str:
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return "—"


def _num(x: float) -> str:
    if math.isclose(x, 2 * math.pi):
        return "2π"
    if math.isclose(x, -2 * math.pi):
        return "−2π"
    text = f"{x:g}"
    return text.replace("-", "−")


def _bounds_text(
    lo: float | None, hi: float | None, *, lo_open: bool | None, hi_open: bool | None
) -> str:
    """The range of a real as the tables show it: ``(0, 5]``, ``≥ 1``, ``finite``."""
    left, right = ("(" if lo_open else "["), (")" if hi_open else "]")
    if lo is not None and hi is not None:
        return f"{left}{_num(lo)}, {_num(hi)}{right}"
    if lo is not None:
        return ("> " if lo_open else "≥ ") + _num(lo)
    if hi is not None:
        return ("< " if hi_open else "≤ ") + _num(hi)
    return "finite"


def validation_rules(cls: type) -> dict[str, str]:
    """What ``__post_init__`` checks, field by field, from the validator calls in its source."""
    post = getattr(cls, "__post_init__", None)
    if post is None:
        return {}
    tree = ast.parse(textwrap.dedent(inspect.getsource(post)))
    env = vars(inspect.getmodule(cls))
    rules: dict[str, str] = {}
    for node in ast.walk(tree):
        if not (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _VALIDATORS
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant)
        ):
            continue
        name = str(node.args[1].value)
        kw = {
            # The bounds are constant expressions of the module (2.0 * math.pi, MODES, ...).
            k.arg: eval(compile(ast.Expression(k.value), "<rule>", "eval"), env)
            for k in node.keywords
            if k.arg
        }
        kind = node.func.id
        if kind == "real_field":
            rules[name] = _bounds_text(
                kw.get("lo"), kw.get("hi"), lo_open=kw.get("lo_open"), hi_open=kw.get("hi_open")
            )
        elif kind == "integer_field":
            hi = kw.get("hi")
            rules[name] = (
                f"integer in [{kw['lo']}, {hi}]" if hi is not None else f"integer ≥ {kw['lo']}"
            )
        elif kind == "string_field":
            choices = kw.get("choices")
            rules[name] = "one of " + ", ".join(f'"{c}"' for c in choices) if choices else "string"
        elif kind == "point_field":
            rules[name] = f"[x, y], each in [−{_num(kw['limit'])}, {_num(kw['limit'])}]"
        elif kind == "bool_field":
            rules[name] = "true or false"
        elif kind == "box_fields":  # two corners (lo, hi) of a box: points, hi above lo
            limit = _num(scenario_module.COORD_LIMIT_M)
            upper = str(typing.cast(ast.Constant, node.args[2]).value)
            rules[name] = f"[x, y], each in [−{limit}, {limit}]"
            rules[upper] = f"[x, y], each in [−{limit}, {limit}], above {name}"
    return rules


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _default_cell(f: dataclasses.Field[Any]) -> str:
    if f.default is not dataclasses.MISSING:
        return "—" if f.default is None else md_code(toml_value(f.default))
    return "required"


def _control_rules() -> dict[str, str]:
    """ControlConfig's own checks: every number > 0, some bounded above, integers where an int."""
    hints = typing.get_type_hints(control_config.ControlConfig)
    rules = {}
    for f in dataclasses.fields(control_config.ControlConfig):
        kind = hints[f.name]
        if kind is str:
            choices = control_config.TRAJECTORY_PROFILES
            rules[f.name] = "one of " + ", ".join(f'"{c}"' for c in choices)
        elif kind is bool:
            rules[f.name] = "true or false"
        elif f.name in control_config.INTEGER_FIELDS:
            rules[f.name] = "integer ≥ 1"
        else:
            hi = control_config.UPPER_BOUNDS.get(f.name)
            rules[f.name] = _bounds_text(0.0, hi, lo_open=True, hi_open=False)
    rules["k2_per_s2"] += ", k1² ≥ 4·k2"
    return rules


def _realism_rules() -> dict[str, str]:
    """RealismConfig's checks, from its tables of bounds."""
    rules = {"profile": "one of " + ", ".join(f'"{p}"' for p in realism_config.PROFILES)}
    for name, b in realism_config.INTEGER_BOUNDS.items():
        rules[name] = f"integer in [{b['lo']}, {b['hi']}]"
    for name, b in realism_config.REAL_BOUNDS.items():
        rules[name] = _bounds_text(
            b.get("lo"), b.get("hi"), lo_open=b.get("lo_open"), hi_open=b.get("hi_open")
        )
    return rules


def _perception_rules() -> dict[str, str]:
    """PerceptionConfig's checks, from its tables of integer minima and real bounds."""
    rules = {}
    for f in dataclasses.fields(perception_config.PerceptionConfig):
        if f.name in perception_config.INTEGER_MINIMA:
            rules[f.name] = f"integer ≥ {perception_config.INTEGER_MINIMA[f.name]}"
        else:
            bounds = perception_config.REAL_BOUNDS.get(f.name, {"lo": 0.0, "lo_open": True})
            rules[f.name] = _bounds_text(
                bounds.get("lo"),
                bounds.get("hi"),
                lo_open=bounds.get("lo_open"),
                hi_open=bounds.get("hi_open"),
            )
    rules["edge_tolerance_m"] += ", < robot.radius_m"
    return rules


def _baseline_rules(cls: type) -> dict[str, str]:
    """A baseline's checks: every field > 0, the projection distance bounded."""
    limit = baseline_config.MAX_PROJECTION_DISTANCE_M
    rules = {f.name: "> 0" for f in dataclasses.fields(cls)}
    rules["projection_distance_m"] = _bounds_text(0.0, limit, lo_open=True, hi_open=False)
    return rules


def _rows(
    cls: type,
    prefix: str,
    *,
    rules: dict[str, str] | None = None,
    skip: tuple[str, ...] = (),
    names: dict[str, str] | None = None,
    sections: bool = False,
) -> list[list[str]]:
    rules = validation_rules(cls) if rules is None else rules
    docs = field_docs(cls)
    rows: list[list[str]] = []
    section = None
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        doc = docs.get(f.name, FieldDoc("", ""))
        if sections and doc.section and doc.section != section:
            section = doc.section
            rows.append([f"**{md_text(section)}**", "", "", "", ""])
        shown = (names or {}).get(f.name, f.name)
        rows.append(
            [
                md_code(prefix + shown),
                unit_of(f.name),
                _default_cell(f),
                md_text(rules.get(f.name, "")),
                md_doc(note_of(prefix + shown, doc.text)),
            ]
        )
    return rows


HEADER = ["field", "unit", "default", "valid", "meaning"]


# The component configs the scenario carries as tables: (class, title, rules, skipped fields).
def _config_tables() -> dict[str, tuple[type, str, dict[str, str], tuple[str, ...]]]:
    derived = tuple(scenario_module.load.DERIVED_FIELDS.get("perception", {}))
    return {
        "control": (
            control_config.ControlConfig,
            "the controller's parameters",
            _control_rules(),
            (),
        ),
        "perception": (
            perception_config.PerceptionConfig,
            "mode vision's perception",
            _perception_rules(),
            derived,
        ),
        "robotarium": (
            baseline_config.RobotariumConfig,
            "the Robotarium baseline (mode robotarium)",
            _baseline_rules(baseline_config.RobotariumConfig),
            (),
        ),
        "orca": (
            baseline_config.OrcaConfig,
            "the ORCA baseline (mode orca)",
            _baseline_rules(baseline_config.OrcaConfig),
            (),
        ),
        "realism": (
            realism_config.RealismConfig,
            "real-robot imperfections the world applies (off by default)",
            _realism_rules(),
            (),
        ),
    }


def _layout_field_names() -> list[str]:
    """Every field of any layout kind, each once, in class then field order."""
    names: list[str] = []
    for cls in scenario_module.LAYOUTS.values():
        names += [f.name for f in dataclasses.fields(cls) if f.name not in names]
    return names


def scenario_field_paths() -> list[str]:
    """Every dotted field path the scenario guide must show (for the tests)."""
    sm = scenario_module
    paths = [f.name for f in dataclasses.fields(sm.Scenario)]
    tables: dict[str, tuple[type, ...]] = {
        "timing": (sm.Timing,),
        "robot": (sm.RobotSpec,),
        "lidar": (sm.LidarSpec,),
        "goal": (sm.GoalSpec,),
        "obstacles[]": (sm.StaticObstacle, sm.MovingObstacle),
        "arena": (sm.Arena,),
    }
    for prefix, classes in tables.items():
        for cls in classes:
            paths += [f"{prefix}.{f.name}" for f in dataclasses.fields(cls)]
    paths += [f"layout.{name}" for name in _layout_field_names()]
    for name, (cls, _, _, skip) in _config_tables().items():
        paths += [f"{name}.{f.name}" for f in dataclasses.fields(cls) if f.name not in skip]
    paths += [f"robots[].start.{f.name}" for f in dataclasses.fields(sm.StartPose)]
    paths += ["robots[].goal.x_m", "robots[].goal.y_m"]
    return list(dict.fromkeys(paths))


def _top_level_rows() -> tuple[list[list[str]], set[str]]:
    """The rows of the top-level keys, and the names of the tables."""
    sm = scenario_module
    hints = typing.get_type_hints(sm.Scenario)
    required = set(sm.TOP_LEVEL_REQUIRED)
    top_docs = field_docs(sm.Scenario)
    top_rules = validation_rules(sm.Scenario)
    rows = []
    tables: set[str] = set()
    for f in dataclasses.fields(sm.Scenario):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind) or f.name in ("layout", "robots", "obstacles", "arena"):
            tables.add(f.name)
            continue
        default = "required" if f.name in required else _default_cell(f)
        rows.append(
            [
                md_code(f.name),
                unit_of(f.name),
                default,
                md_text(top_rules.get(f.name, "")),
                md_doc(note_of(f.name, top_docs[f.name].text if f.name in top_docs else "")),
            ]
        )
    return rows, tables


def _layout_section() -> list[str]:
    sm = scenario_module
    rows: list[list[str]] = []
    seen: set[str] = set()
    for cls in sm.LAYOUTS.values():
        for row in _rows(cls, "layout."):
            if row[0] not in seen:  # n (and kind) are in every kind: show them once
                seen.add(row[0])
                if row[0] == md_code("layout.kind"):
                    row[2] = "required"
                rows.append(row)
    kind_rows = []
    for kind in sm.LAYOUT_KINDS:
        needs, optional = sm.layout_fields(kind)
        kind_rows.append(
            [
                md_code(f'"{kind}"'),
                ", ".join(map(md_code, needs)) or "—",
                ", ".join(map(md_code, optional)) or "—",
            ]
        )
    return [
        "### `[layout]` — required\n",
        table(HEADER, rows),
        "Which `[layout]` fields each kind takes (any other is rejected):\n",
        table(["kind", "required", "optional"], kind_rows),
    ]


def _obstacle_rows() -> list[list[str]]:
    sm = scenario_module
    rows = _rows(sm.StaticObstacle, "obstacles[].")
    shown = {row[0] for row in rows}
    return rows + [row for row in _rows(sm.MovingObstacle, "obstacles[].") if row[0] not in shown]


def scenario_fields() -> str:
    sm = scenario_module
    top_rows, known = _top_level_rows()
    out = ["### Top level\n", table(HEADER, top_rows)]
    simple = {
        "timing": (sm.Timing, "`[timing]` — optional"),
        "robot": (sm.RobotSpec, "`[robot]` — optional, the same for every robot"),
        "lidar": (sm.LidarSpec, "`[lidar]` — optional"),
        "goal": (sm.GoalSpec, "`[goal]` — optional"),
    }
    for name, (cls, title) in simple.items():
        out += [f"### {title}\n", table(HEADER, _rows(cls, f"{name}."))]
    configs = _config_tables()
    expected = {"timing", "robot", "lidar", "goal", "layout", "robots", "obstacles", "arena"}
    expected |= set(configs)
    if known != expected:
        raise ReferenceError(
            f"swarm.scenario.Scenario has tables {sorted(known)}; the scenario guide documents "
            f"{sorted(expected)}: update docs/scripts/gen_reference.py"
        )
    out += _layout_section()
    pose_rows = _rows(sm.StartPose, "robots[].start.")
    limit = _num(sm.COORD_LIMIT_M)
    goal_rows = [
        [
            md_code(f"robots[].goal.{axis}"),
            "m",
            "required",
            md_text(f"[−{limit}, {limit}]"),
            md_text(note_of(f"robots[].goal.{axis}", "")),
        ]
        for axis in ("x_m", "y_m")
    ]
    out += [
        '### `[[robots]]` — one per robot, only with `layout.kind = "explicit"`\n',
        "Robot ids are the order of the tables (0, 1, ...). Written as inline tables: "
        "`start = { x_m = ..., y_m = ..., theta_rad = ... }`, `goal = { x_m = ..., y_m = ... }`.\n",
        table(HEADER, pose_rows + goal_rows),
        "### `[[obstacles]]` — optional, any number\n",
        "Static with `center_m`, moving with `waypoints_m` (and then `speed_mps`, `loop`).\n",
        table(HEADER, _obstacle_rows()),
        "### `[arena]` — optional walls\n",
        table(HEADER, _rows(sm.Arena, "arena.")),
    ]
    for name, (cls, title, rules, skip) in configs.items():
        module = cls.__module__
        out += [
            f"### `[{name}]` — optional, {title}\n",
            f"Every robot runs the same `{cls.__name__}` ([source](../reference/code/"
            f"{module}.md)); omitted fields keep the defaults below.\n",
            table(HEADER, _rows(cls, f"{name}.", rules=rules, skip=skip, sections=True)),
        ]
    return "\n".join(out)


# ------------------------------------------------------------------------------------------
# Source pages
# ------------------------------------------------------------------------------------------

SOURCE_FILES = (
    "agent/control/trajectory.py",
    "agent/control/tracking.py",
    "agent/control/barriers.py",
    "agent/control/symmetry.py",
    "agent/control/qp.py",
    "agent/control/controller.py",
    "agent/control/pipeline.py",
    "agent/control/modes/__init__.py",
    "agent/control/modes/tracking.py",
    "agent/control/modes/cbf.py",
    "agent/control/modes/brake.py",
    "agent/control/modes/baseline.py",
    "agent/control/modes/robotarium.py",
    "agent/control/modes/orca.py",
    "agent/control/perception/__init__.py",
    "agent/control/perception/obstacles.py",
    "agent/control/perception/segmentation.py",
    "agent/control/perception/tracking.py",
    "agent/control/perception/types.py",
    "swarm/config/validate.py",
    "swarm/config/control.py",
    "swarm/config/perception.py",
    "swarm/config/baselines.py",
    "swarm/config/realism.py",
    "world/realism.py",
    "swarm/scenario/specs.py",
    "swarm/scenario/layouts.py",
    "swarm/scenario/obstacles.py",
    "swarm/scenario/schema.py",
    "swarm/scenario/load.py",
    "swarm/modes.py",
    "swarm/keys.py",
    "swarm/interest.py",
    "swarm/messages.py",
    "swarm/metrics.py",
    "swarm/geometry.py",
)


def source_page_path(path: str) -> str:
    """A package's ``__init__.py`` gets the package's own page (agent.control.perception.md)."""
    module = path.removesuffix(".py").removesuffix("/__init__")
    return "reference/code/" + module.replace("/", ".") + ".md"


def source_page(path: str) -> str:
    text = (REPO / path).read_text(encoding="utf-8")
    fence = "````" if "```" in text else "```"
    return (
        f"# `{path}`\n\n"
        f"The file as it is in the repository (included at build time).\n\n"
        f'{fence}python linenums="1"\n{text}\n{fence}\n'
    )


# ------------------------------------------------------------------------------------------
# Entry points
# ------------------------------------------------------------------------------------------


def pages() -> dict[str, Callable[[], str]]:
    """Every generated page: its path under docs/ and the function that writes it."""
    out: dict[str, Callable[[], str]] = {
        "reference/cli.md": cli_reference,
        "reference/wire.md": wire_reference,
        "reference/summary.md": summary_reference,
    }
    for path in SOURCE_FILES:
        out[source_page_path(path)] = functools.partial(source_page, path)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write the generated reference pages.")
    parser.add_argument("--out", type=Path, required=True, help="folder to write them into")
    args = parser.parse_args(argv)
    for rel, make in pages().items():
        target = args.out / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(make(), encoding="utf-8")
        print(target)
    target = args.out / "scenario-fields.md"
    target.write_text(scenario_fields(), encoding="utf-8")
    print(target)
    return 0


if __name__ == "__main__":
    sys.exit(main())
