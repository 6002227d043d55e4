"""The one configuration error type and the field validators every config uses."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from swarm.config.baselines import OrcaConfig
from swarm.config.control import ControlConfig
from swarm.config.perception import PerceptionConfig
from swarm.config.validate import (
    ConfigError,
    check_bool,
    check_integer,
    check_keys,
    check_point,
    check_real,
    check_string,
)
from swarm.faults import FaultConfig, FaultConfigError
from swarm.scenario import ScenarioError, parse_scenario


def test_error_names_field_and_reason() -> None:
    error = ConfigError("control.k1_per_s", "must be > 0, got -1")
    assert (error.field, error.reason, error.source) == (
        "control.k1_per_s",
        "must be > 0, got -1",
        None,
    )
    assert str(error) == "control.k1_per_s: must be > 0, got -1"
    located = error.located("x.toml")
    assert str(located) == "x.toml: control.k1_per_s: must be > 0, got -1"
    assert located.located("y.toml").source == "x.toml"  # the first origin is kept


def test_error_moves_down_a_level() -> None:
    assert ConfigError("radius_m", "bad").within("obstacles[2]").field == "obstacles[2].radius_m"
    assert ConfigError("[0]", "bad").within("center_m").field == "center_m[0]"
    assert ConfigError("", "bad").within("layout").field == "layout"


def test_error_survives_pickling() -> None:
    error = ConfigError("robot.radius_m", "must be in [0.01, 2], got 5", source="s.toml")
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is ConfigError
    assert (back.field, back.reason, back.source, str(back)) == (
        error.field,
        error.reason,
        error.source,
        str(error),
    )


def test_scenario_error_is_the_config_error() -> None:
    assert ScenarioError is ConfigError


@pytest.mark.parametrize(
    ("value", "kw", "reason"),
    [
        (True, {}, "must be a number, got bool True"),
        ("1", {}, "must be a number, got str '1'"),
        (math.nan, {}, "must be finite, got nan"),
        (-1, {"lo": 0.0, "lo_open": True}, "must be > 0, got -1"),
        (6.0, {"lo": 0.0, "hi": 5.0, "lo_open": True}, "must be in (0, 5], got 6"),
        (1.0, {"hi": 1.0, "hi_open": True}, "must be < 1, got 1"),
        (0.5, {"lo": 1.0}, "must be ≥ 1, got 0.5"),
    ],
)
def test_check_real_rejects(value: object, kw: dict[str, object], reason: str) -> None:
    with pytest.raises(ConfigError) as info:
        check_real("t.x", value, **kw)  # type: ignore[arg-type]
    assert (info.value.field, info.value.reason) == ("t.x", reason)


def test_check_real_normalizes() -> None:
    assert check_real("x", 3, lo=0.0) == 3.0 and type(check_real("x", 3)) is float
    assert check_real("x", np.float32(0.5)) == 0.5


def test_other_checks() -> None:
    assert check_integer("n", np.int64(4), lo=1) == 4
    with pytest.raises(ConfigError, match=r"^n: must be an integer, got bool True$"):
        check_integer("n", True, lo=1)
    with pytest.raises(ConfigError, match=r"^n: must be in \[1, 3\], got 4$"):
        check_integer("n", 4, lo=1, hi=3)
    with pytest.raises(ConfigError, match=r"^b: must be true or false, got int 1$"):
        check_bool("b", 1)
    with pytest.raises(ConfigError, match=r"^k: must be one of \['a', 'b'\], got 'c'$"):
        check_string("k", "c", choices=("a", "b"))
    assert check_point("p", [1, 2], limit=10.0) == (1.0, 2.0)
    with pytest.raises(ConfigError) as info:
        check_point("p", [1, 20], limit=10.0)
    assert info.value.field == "p[1]"
    with pytest.raises(ConfigError, match=r"^t\.lop: unknown field \(did you mean 'loop'\?\)$"):
        check_keys({"lop": 1}, known=["loop", "radius_m"], path="t")


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: ControlConfig(k1_per_s=-1.0), "control.k1_per_s"),
        (lambda: ControlConfig(max_neighbors=2.5), "control.max_neighbors"),  # type: ignore[arg-type]
        (lambda: ControlConfig(speed_fraction=1.5), "control.speed_fraction"),
        (lambda: PerceptionConfig(min_points=2), "perception.min_points"),
        (lambda: PerceptionConfig(min_arc_rad=4.0), "perception.min_arc_rad"),
        (lambda: OrcaConfig(projection_distance_m=0.6), "orca.projection_distance_m"),
    ],
)
def test_configs_name_their_field(build: object, field: str) -> None:
    with pytest.raises(ConfigError) as info:
        build()  # type: ignore[operator]
    assert info.value.field == field
    assert str(info.value).startswith(field + ": ")


def test_loader_keeps_the_config_errors_field() -> None:
    """A config's error reaches the scenario's caller with its field, not re-parsed text."""
    table = {
        "name": "t",
        "mode": "state",
        "duration_s": 10.0,
        "layout": {"kind": "circle", "n": 2, "radius_m": 1.0},
        "control": {"k1_per_s": -1.0},
    }
    with pytest.raises(ScenarioError) as info:
        parse_scenario(table, source="mine.toml")
    assert (info.value.field, info.value.source) == ("control.k1_per_s", "mine.toml")
    assert info.value.reason == "must be > 0, got -1"


def test_fault_config_errors_are_config_errors() -> None:
    with pytest.raises(FaultConfigError) as info:
        FaultConfig(loss_share=1.0)
    assert isinstance(info.value, ConfigError)
    assert (info.value.field, info.value.reason) == ("inject loss", "must be in [0, 1), got 1")
