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
from swarm.scenario import MAX_ROBOTS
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


# --- encode_many: the batch encoder of the world's per-robot messages ------------------------

# Every width msgpack gives a non-negative integer (fixint, uint8/16/32/64), at its edges.
_TICKS = [0, 1, 127, 128, 255, 256, 65535, 65536, 2**32 - 1, 2**32, 2**63 - 1]
# Floats at the edges of float64: signed zeros, subnormals, the extremes, inf and NaNs with
# other payloads and signs (the encoder checks nothing: the bits must pass through unchanged).
_EDGES = np.array(
    [0x0, 0x8000000000000000, 0x1, 0x800FFFFFFFFFFFFF, 0x0010000000000000, 0x7FEFFFFFFFFFFFFF,
     0xFFEFFFFFFFFFFFFF, 0x7FF0000000000000, 0xFFF0000000000000, 0x7FF8000000000000,
     0xFFF8000000000001, 0x7FF0000000000001, 0x3FF0000000000000, 0x3CB0000000000000],
    dtype=np.uint64,
).view(np.float64)  # fmt: skip
_ODOM_COLUMNS = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps")


def _floats(rng: np.random.Generator, n: int, dtype: type) -> np.ndarray:
    """n floats of ``dtype``: the edge cases first (as many as fit), then random bit patterns
    (every exponent, NaN payloads) and ordinary values, shuffled."""
    bits = np.uint64 if dtype is np.float64 else np.uint32
    patterns = rng.integers(0, np.iinfo(bits).max, size=n, dtype=bits, endpoint=True)
    ordinary = rng.normal(0.0, 10.0, size=n)
    with np.errstate(over="ignore", invalid="ignore"):  # float32: the extremes go inf, NaN
        pool = [_EDGES.astype(dtype), patterns.view(dtype), ordinary.astype(dtype)]
    return rng.permutation(np.concatenate(pool)[:n])


@pytest.mark.parametrize("n", [1, 2, 100, MAX_ROBOTS])
@pytest.mark.parametrize("tick", _TICKS)
def test_odom_encode_many_is_the_generic_encoding_bit_for_bit(n: int, tick: int) -> None:
    """The world's odometry of 1 to MAX_ROBOTS robots at once (an Odom names no robot: its key
    does), for every width of the tick and the stamp and pose at every float edge."""
    rng = np.random.default_rng([n, tick])
    columns = _floats(rng, 5 * n, np.float64).reshape(5, n)
    for t_s in [*_EDGES.tolist(), 0.02 * tick]:
        got = Odom.encode_many(
            shared={"t_s": t_s, "tick": tick},
            columns=dict(zip(_ODOM_COLUMNS, columns, strict=True)),
        )
        want = [
            Odom(t_s=t_s, tick=tick, **dict(zip(_ODOM_COLUMNS, row, strict=True))).encode()
            for row in columns.T.tolist()
        ]
        assert got == want


# 4 · beams bytes: bin 8 up to 63 beams, bin 16 up to 16383, bin 32 beyond.
@pytest.mark.parametrize("beams", [1, 63, 64, 360, 16383, 16384])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_scan_encode_many_is_the_generic_encoding_bit_for_bit(beams: int, dtype: type) -> None:
    """Scans of one beam count, the ranges float32 already or cast to it, the stamp shared or
    one per scan ([realism] stamp errors)."""
    rng = np.random.default_rng(beams)
    n = 5
    # float64: values a float32 holds exactly, so that the cast to the wire's float32 is exact
    # (the world casts its float64 ranges once before encoding). A NaN with a payload raises
    # numpy's invalid flag when cast, here and on either encoder's path.
    with np.errstate(invalid="ignore"):
        ranges = _floats(rng, n * beams, np.float32).astype(dtype).reshape(n, beams)
    stamps = _floats(rng, n, np.float64)
    shared = {
        "tick": 128,
        "angle_min_rad": -0.0,
        "angle_increment_rad": 2 * math.pi / beams,
        "range_min_m": 0.12,
        "range_max_m": 3.5,
    }
    with np.errstate(invalid="ignore"):  # the generic encoder casts each row itself
        want = [
            Scan(t_s=t_s, ranges_m=row, **shared).encode()
            for t_s, row in zip(stamps.tolist(), ranges, strict=True)
        ]
        got = Scan.encode_many(shared=shared, columns={"ranges_m": ranges, "t_s": stamps})
        assert got == want
        shared["t_s"] = 0.1
        same_stamp = Scan.encode_many(shared=shared, columns={"ranges_m": ranges})
        assert same_stamp == [Scan(ranges_m=row, **shared).encode() for row in ranges]


_REST = {"y_m": 0.0, "theta_rad": 0.0, "v_mps": 0.0, "omega_radps": 0.0}


@pytest.mark.parametrize(
    ("shared", "columns", "why"),
    [
        ({"t_s": 0.0, **_REST}, {"x_m": np.zeros(2)}, "exactly once"),  # no tick
        ({"t_s": 0.0, "tick": 1, **_REST}, {"x_m": np.zeros(2), "t_s": np.zeros(2)}, "once"),
        ({"t_s": 0.0, "tick": 1, "x_m": 0.0, **_REST}, {}, "no column"),
        ({"t_s": 0.0, "tick": 1, **_REST}, {"x_m": np.zeros((2, 1))}, "a column must be"),
        ({"t_s": 0.0, "x_m": 0.0, **_REST}, {"tick": np.zeros(2)}, "a column must be"),  # int
        ({"t_s": 0.0, "tick": 1, **_REST}, {"x_m": np.zeros(2, dtype=int)}, "must be floats"),
        ({"t_s": 0.0, "tick": 1, **_REST, "y_m": None}, {"y_m": np.zeros(3)}, "once"),
    ],
)
def test_encode_many_refuses_what_it_cannot_encode_exactly(
    shared: dict, columns: dict, why: str
) -> None:
    with pytest.raises(TypeError, match=why):
        Odom.encode_many(shared=shared, columns=columns)


def test_encode_many_refuses_columns_of_different_lengths() -> None:
    shared = {"t_s": 0.0, "tick": 1, "theta_rad": 0.0, "v_mps": 0.0, "omega_radps": 0.0}
    with pytest.raises(TypeError, match="y_m: a column must be"):
        Odom.encode_many(shared=shared, columns={"x_m": np.zeros(2), "y_m": np.zeros(3)})
