"""Codecs: every message round-trips; every malformed payload is a DecodeError, nothing else."""

from __future__ import annotations

import contextlib
import dataclasses
import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.messages import (
    _MISSING,
    MAX_ARRAY_VALUES,
    MAX_COUNTER_NAME,
    MAX_COUNTERS,
    Assignment,
    Clock,
    Cmd,
    DecodeError,
    Event,
    JoinRequest,
    Message,
    Odom,
    Peer,
    Scan,
    Telemetry,
    Truth,
)
from tests.fakes.messages import SAMPLES


def _same(a: Message, b: Message) -> bool:
    for f in a.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, np.ndarray):
            if not np.array_equal(np.asarray(x, dtype=np.float32), y):
                return False
        elif isinstance(x, float) and math.isnan(x):
            if not math.isnan(y):
                return False
        elif x != y:
            return False
    return True


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg: Message) -> None:
    assert _same(msg, type(msg).decode(msg.encode()))


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_every_field_without_a_default_is_required_and_every_field_typed(msg: Message) -> None:
    obj = msgpack.unpackb(msg.encode())
    defaults = {
        f.name: f.default for f in dataclasses.fields(msg) if f.default is not dataclasses.MISSING
    }
    for key in [k for k in obj if k != "schema"]:
        missing = {k: v for k, v in obj.items() if k != key}
        if key in defaults:  # optional on the wire (an older sender): decodes to the default
            got = type(msg).decode(msgpack.packb(missing))
            assert getattr(got, key) == defaults[key]
            assert _same(dataclasses.replace(got, **{key: getattr(msg, key)}), msg)
        else:
            with pytest.raises(DecodeError, match=key):
                type(msg).decode(msgpack.packb(missing))
        wrong = {**obj, key: [1, 2]}  # a list is never a valid field value
        with pytest.raises(DecodeError, match=key):
            type(msg).decode(msgpack.packb(wrong))


def test_only_the_fields_added_after_the_first_schema_are_optional() -> None:
    """The hardware messages stay exactly DESIGN.md's fields, all required; the join's later
    additions (rejoin, the claim token) are optional, so an older agent or world still joins."""
    optional = {
        (type(m).__name__, name)
        for m in SAMPLES
        for name, _, _, _, default in type(m)._fields()
        if default is not _MISSING
    }
    assert optional == {
        ("JoinRequest", "rejoin"),
        ("JoinRequest", "token"),
        ("Assignment", "token"),
    }
    old = msgpack.packb({"schema": 1, "want_id": 2, "name": "old agent"})
    assert JoinRequest.decode(old) == JoinRequest(want_id=2, name="old agent")
    with pytest.raises(DecodeError, match="token: expected str"):
        JoinRequest.decode(msgpack.packb({"schema": 1, "want_id": 2, "name": "x", "token": 7}))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", True, None])
def test_non_finite_or_mistyped_numbers_are_rejected(bad: object) -> None:
    obj = msgpack.unpackb(SAMPLES[0].encode())
    with pytest.raises(DecodeError, match="x_m"):
        Odom.decode(msgpack.packb({**obj, "x_m": bad}))


def test_schema_and_shape_checks() -> None:
    obj = msgpack.unpackb(SAMPLES[2].encode())
    with pytest.raises(DecodeError, match="schema"):
        Scan.decode(msgpack.packb({**obj, "schema": 2}))
    with pytest.raises(DecodeError, match="fit in 2π"):  # beam count disagrees with angles
        Scan.decode(msgpack.packb({**obj, "angle_increment_rad": 0.1}))
    with pytest.raises(DecodeError, match="float32"):
        Scan.decode(msgpack.packb({**obj, "ranges_m": b"\x00\x00\x00"}))
    with pytest.raises(DecodeError, match="exceed"):
        Scan.decode(msgpack.packb({**obj, "ranges_m": b"\x00" * 4 * (MAX_ARRAY_VALUES + 1)}))
    nan_ranges = np.full(360, np.nan, dtype="<f4").tobytes()
    with pytest.raises(DecodeError, match="NaN"):
        Scan.decode(msgpack.packb({**obj, "ranges_m": nan_ranges}))
    with pytest.raises(DecodeError, match="map"):
        Odom.decode(msgpack.packb([1, 2, 3]))
    with pytest.raises(DecodeError, match="msgpack"):
        Odom.decode(b"\xc1")
    with pytest.raises(DecodeError, match="qp_status"):
        Telemetry.decode(msgpack.packb({**msgpack.unpackb(SAMPLES[4].encode()), "qp_status": 9}))


@pytest.mark.parametrize(
    ("counters", "why"),
    [
        ({"decode_errors": -1}, "decode_errors: expected a count"),
        ({"decode_errors": 1.0}, "decode_errors: expected a count"),
        ({"decode_errors": True}, "decode_errors: expected a count"),
        ({"decode_errors": "x" * 1000}, "decode_errors: expected a count"),
        ({"x" * (MAX_COUNTER_NAME + 1): 1}, "a name is not a string"),
        ({b"decode_errors": 1}, "a name is not a string"),
        ({f"c{i}": 1 for i in range(MAX_COUNTERS + 1)}, "exceed the limit"),
        ([1, 2], "expected dict"),
    ],
)
def test_telemetry_counters_are_names_and_counts(counters: object, why: str) -> None:
    obj = msgpack.unpackb(SAMPLES[4].encode())
    assert obj["counters"] == {"decode_errors": 2, "implausible": 1}
    with pytest.raises(DecodeError, match=f"Telemetry.counters.*{why}"):
        Telemetry.decode(msgpack.packb({**obj, "counters": counters}))
    # A name this build does not know is passed on (a newer agent): the summary drops it.
    unknown = Telemetry.decode(msgpack.packb({**obj, "counters": {"a_newer_counter": 3}}))
    assert unknown.counters == {"a_newer_counter": 3}


@settings(max_examples=2000)
@given(st.binary(max_size=512))
def test_random_bytes_only_ever_raise_decode_error(payload: bytes) -> None:
    for cls in (Odom, Cmd, Scan, Peer, Telemetry, Truth, Clock, Event, JoinRequest, Assignment):
        with contextlib.suppress(DecodeError):
            cls.decode(payload)


_values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**63), 2**64 - 1),
    st.floats(),
    st.text(max_size=8),
    st.binary(max_size=64),
    st.lists(st.integers(-(2**63), 2**64 - 1), max_size=3),
)


@settings(max_examples=2000)
@given(
    st.dictionaries(
        st.sampled_from(
            [
                "schema",
                "t_s",
                "tick",
                "x_m",
                "y_m",
                "theta_rad",
                "v_mps",
                "omega_radps",
                "ranges_m",
                "id",
                "radius_m",
            ]
        ),
        _values,
    )
)
def test_wrong_shaped_msgpack_only_ever_raises_decode_error(obj: dict) -> None:
    payload = msgpack.packb({**obj, "schema": obj.get("schema", 1)})
    for cls in (Odom, Cmd, Scan, Peer):
        try:
            msg = cls.decode(payload)
        except DecodeError:
            continue
        # Anything accepted is fully valid: finite numbers, non-negative ticks.
        assert all(
            math.isfinite(getattr(msg, f))
            for f in msg.__dataclass_fields__
            if isinstance(getattr(msg, f), float)
        )


@pytest.mark.parametrize(
    ("change", "expect"),
    [
        ({}, None),  # the fast path
        ({"x_m": 1}, None),  # an integer where a float goes: the field-by-field path takes it
        ({"extra": "ignored"}, None),
        ({"tick": 2**63}, "tick: out of range"),
        ({"tick": -1}, "tick: out of range"),
        ({"tick": True}, "tick: expected an integer"),
        ({"y_m": math.inf}, "y_m: not finite"),
        ({"x_m": math.nan, "y_m": -math.inf}, "x_m: not finite"),
    ],
)
def test_the_fast_path_of_a_scalar_message_decides_as_the_field_by_field_one(
    change: dict, expect: str | None
) -> None:
    """Odom, Cmd and Peer decode through a fast path that falls back to the field-by-field
    checks; whatever it accepts, the field-by-field decoder accepts with the same values."""
    peer = next(m for m in SAMPLES if isinstance(m, Peer))
    raw = msgpack.packb({**msgpack.unpackb(peer.encode()), **change})
    if expect is not None:
        with pytest.raises(DecodeError, match=expect):
            Peer.decode(raw)
        return
    obj = msgpack.unpackb(raw)
    want = {
        f.name: float(obj[f.name]) if f.type == "float" else obj[f.name]
        for f in dataclasses.fields(Peer)
    }
    got = Peer.decode(raw)
    assert dataclasses.asdict(got) == want
    assert all(type(getattr(got, f)) is type(v) for f, v in want.items())


def test_encoding_is_msgpack_packb_and_a_failed_encoding_leaves_nothing_behind() -> None:
    """Messages encode through one msgpack Packer per thread: the bytes of ``packb``, and a pack
    that raises (a value msgpack cannot pack) does not leak into the next message's bytes."""
    for msg in SAMPLES:
        obj = msgpack.unpackb(msg.encode())
        assert msg.encode() == msgpack.packb(obj, use_bin_type=True)
    tel = next(m for m in SAMPLES if isinstance(m, Telemetry))
    with pytest.raises(TypeError):
        dataclasses.replace(tel, counters={"x": object()}).encode()
    assert tel.encode() == msgpack.packb(msgpack.unpackb(tel.encode()), use_bin_type=True)
    assert type(tel).decode(tel.encode()).counters == tel.counters
