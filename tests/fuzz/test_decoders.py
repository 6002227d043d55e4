"""Fuzzing every decoder of untrusted bytes: the swarm's msgpack messages and the hardware
adapter's ROS 2 CDR input.

Properties:

* a decoder raises its own error (``DecodeError``; ``MappingError`` for CDR) and nothing else,
  whatever the bytes: random bytes, truncated and oversized encodings, valid msgpack of the wrong
  shape (wrong types, missing and extra fields, wrong schema versions), NaN/inf in every float
  field and array, huge arrays and huge declared lengths;
* what a decoder accepts is fully valid (finite numbers, ticks in range, float32 arrays of the
  declared shape) and re-encodes to a message that decodes again;
* at the node boundary, a rejected message never moves a robot: the world keeps the robot's
  previous command (or none) and counts the rejection in ``decode_errors``; the hardware adapter
  sends nothing to the robot; the agent never hands a rejected odometry to its controller.

Each decoder gets ``CASES`` (10 000) generated cases from a seeded loop (the same kinds of input
as the hypothesis strategies, ~100× cheaper per case than a hypothesis example, so that the file
stays well under two minutes on two shared cores), ``HYPOTHESIS_CASES`` hypothesis examples
(which shrink a failure to a minimal input) and a deterministic, exhaustive set of edge cases
(every truncation of every sample, every field dropped or mistyped, every float field
non-finite, ...). ``deadline=None``: the machine is shared, a slow example is not a failure.
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Callable, Iterator
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agent.node import AgentNode, AgentNodeConfig
from hw_adapter import mapping
from hw_adapter.mapping import MappingConfig, MappingError, MappingState
from hw_adapter.node import HwNode, HwNodeConfig
from swarm.keys import Keys
from swarm.messages import (
    MAX_ARRAY_VALUES,
    MAX_PAYLOAD_BYTES,
    Cmd,
    DecodeError,
    Message,
    Odom,
    Scan,
)
from swarm.scenario import load_scenario
from swarm.session import SessionConfig
from tests.fakes.messages import SAMPLES, FakeSample
from tests.fakes.ros import laser_scan, odometry
from world.node import WorldNode, WorldNodeConfig

CASES = 10_000  # seeded generated cases per decoder and per node boundary
HYPOTHESIS_CASES = 500  # hypothesis examples per decoder, on top
SEED = 20240507
KEYS = Keys()
FUZZ = settings(
    max_examples=HYPOTHESIS_CASES,
    deadline=None,
    database=None,  # a fixed budget per run, not a replay of earlier failures
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

BY_CLASS: dict[type[Message], list[Message]] = {}
for _m in SAMPLES:
    BY_CLASS.setdefault(type(_m), []).append(_m)
DECODERS = list(BY_CLASS)
ENCODED = {cls: [m.encode() for m in msgs] for cls, msgs in BY_CLASS.items()}
OBJECTS = {cls: [msgpack.unpackb(p) for p in ps] for cls, ps in ENCODED.items()}
NON_FINITE = (math.nan, math.inf, -math.inf)

# Values of every msgpack type, each wrong for most fields.
JUNK: list[Any] = [
    None,
    True,
    False,
    0,
    -1,
    2**63,
    2**64 - 1,
    -(2**63),
    1.0e308,
    -0.0,
    *NON_FINITE,
    "",
    "1.0",
    "x" * 300,
    b"",
    b"\x00\x00\x80\x7f",  # one float32 inf
    b"\x00\x00\xc0\x7f",  # one float32 NaN
    b"\x01\x02\x03",
    [],
    [1, 2],
    {},
    {"a": 1},
    msgpack.ExtType(5, b"ext"),
]
# Headers that declare far more than follows: array32, map32, bin32, str32, ext32 of 4 G items.
HUGE_HEADERS = [b"\xdd\xff\xff\xff\xff", b"\xdf\xff\xff\xff\xff", b"\xc6\xff\xff\xff\xff"]
HUGE_HEADERS += [b"\xdb\xff\xff\xff\xff", b"\xc9\xff\xff\xff\xff\x01"]
DEEP = b"\x91" * 100_000 + b"\xc0"  # an array in an array in ... 100 000 deep


# --- what an accepted message must be ----------------------------------------------------------


def _assert_valid(msg: Message) -> None:
    """Everything a decoder accepts is fully valid and survives a re-encode."""
    for name, ann, cols, inf_ok, _ in type(msg)._fields():
        value = getattr(msg, name)
        if ann == "float" or (ann == "float | None" and value is not None):
            assert type(value) is float and math.isfinite(value), (name, value)
        elif ann == "int" or (ann == "int | None" and value is not None):
            assert type(value) is int and 0 <= value < 2**63, (name, value)
        elif ann == "np.ndarray":
            assert value.dtype == np.float32, name
            assert value.ndim == (2 if cols else 1) and (not cols or value.shape[1] == cols)
            assert not np.isnan(value).any(), name
            if inf_ok:
                assert (value >= 0).all(), name  # only a scan has infs: no return, never < 0
            else:
                assert np.isfinite(value).all(), name
    again = type(msg).decode(msg.encode())
    assert again.encode() == msg.encode()


def _decode(cls: type[Message], payload: bytes) -> bool:
    """True if accepted (and then valid); a DecodeError is a rejection; anything else fails."""
    try:
        msg = cls.decode(payload)
    except DecodeError:
        return False
    assert isinstance(msg, cls)
    _assert_valid(msg)
    return True


# --- hypothesis strategies ---------------------------------------------------------------------

_any_value = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(2**63), 2**64 - 1),
        st.floats(),  # NaN and ±inf included
        st.text(max_size=12),
        st.binary(max_size=48),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=8,
)


@st.composite
def _float32_bytes(draw: st.DrawFn) -> bytes:
    """An array field: any length up to past the limit, random values with NaN/inf sprinkled
    in, sometimes a byte count that is not a whole number of float32."""
    n = draw(
        st.one_of(
            st.integers(0, 64),
            st.integers(0, 4096),
            st.sampled_from([MAX_ARRAY_VALUES, MAX_ARRAY_VALUES + 1]),
        )
    )
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    with np.errstate(over="ignore"):  # 3e38 × a normal value: some overflow to ±inf, wanted
        a = rng.normal(scale=draw(st.sampled_from([1.0, 1e3, 3e38])), size=n).astype("<f4")
    if n and draw(st.booleans()):
        idx = rng.integers(0, n, size=draw(st.integers(1, 3)))
        a[idx] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    if n and draw(st.booleans()):
        a = np.abs(a)  # a plausible scan
    return a.tobytes() + b"\x00" * draw(st.sampled_from([0, 0, 0, 1, 2, 3]))


@st.composite
def _wrong_shape(draw: st.DrawFn, cls: type[Message]) -> bytes:
    """A valid encoding with 1–4 fields dropped, mistyped, made non-finite, given an odd array,
    or with an extra field (the schema field included)."""
    obj = dict(draw(st.sampled_from(OBJECTS[cls])))
    names = list(obj)
    ops = draw(
        st.lists(
            st.tuples(
                st.sampled_from(["drop", "retype", "junk", "extra", "nonfinite", "array"]),
                st.sampled_from(names),
            ),
            min_size=1,
            max_size=4,
        )
    )
    for op, name in ops:
        if op == "drop":
            obj.pop(name, None)
        elif op == "retype":
            obj[name] = draw(_any_value)
        elif op == "junk":
            obj[name] = draw(st.sampled_from(JUNK))
        elif op == "extra":
            obj[draw(st.text(max_size=8))] = draw(_any_value)
        elif op == "nonfinite":
            obj[name] = draw(st.sampled_from(NON_FINITE))
        else:
            obj[name] = draw(_float32_bytes())
    return msgpack.packb(obj, use_bin_type=True)


def payloads(cls: type[Message]) -> st.SearchStrategy[bytes]:
    encoded = st.sampled_from(ENCODED[cls])
    return st.one_of(
        st.binary(max_size=512),  # random bytes
        encoded.flatmap(lambda p: st.integers(0, len(p) - 1).map(lambda k: p[:k])),  # truncated
        st.tuples(encoded, st.binary(min_size=1, max_size=64)).map(lambda t: t[0] + t[1]),
        st.tuples(encoded, st.integers(0, 4096), st.binary(min_size=1, max_size=8)).map(
            lambda t: t[0][: t[1]] + t[2] + t[0][t[1] + len(t[2]) :]  # bytes overwritten
        ),
        _wrong_shape(cls),
        _any_value.map(lambda v: msgpack.packb(v, use_bin_type=True)),  # any msgpack at all
        st.tuples(st.sampled_from(HUGE_HEADERS), st.binary(max_size=32)).map(lambda t: t[0] + t[1]),
    )


# --- deterministic edge cases ------------------------------------------------------------------


def edge_cases(cls: type[Message]) -> Iterator[bytes]:
    """Every truncation of every sample; every field dropped, mistyped, non-finite; arrays with
    NaN/inf at each end and the middle, odd byte counts, one value over the limit; every schema
    version but 1; trailing bytes; a payload over the size limit; huge declared lengths."""
    for p in ENCODED[cls]:
        for k in range(len(p)):
            yield p[:k]
        yield p + b"\xc0"
        yield p + p
    for obj in OBJECTS[cls]:
        for name in obj:
            yield msgpack.packb({k: v for k, v in obj.items() if k != name})
            for junk in JUNK:
                yield msgpack.packb({**obj, name: junk})
            if isinstance(obj[name], bytes):
                n = max(1, len(obj[name]) // 4)
                for pos in sorted({0, n // 2, n - 1}):
                    for bad in NON_FINITE:
                        a = np.ones(n, dtype="<f4")
                        a[pos] = bad
                        yield msgpack.packb({**obj, name: a.tobytes()})
                for extra in (1, 2, 3):
                    yield msgpack.packb({**obj, name: obj[name] + b"\x00" * extra})
                yield msgpack.packb({**obj, name: b"\x00" * 4 * (MAX_ARRAY_VALUES + 1)})
        for schema in (0, 2, -1, 255, True, 1.0, "1", None, [1]):
            yield msgpack.packb({**obj, "schema": schema})
        yield msgpack.packb({**obj, "unknown_field": [1, 2, 3]})  # extra fields are ignored
        yield msgpack.packb({**obj, 7: 1}, strict_types=False)  # a non-string key
    yield ENCODED[cls][0] + b"\x00" * (MAX_PAYLOAD_BYTES + 1)
    yield msgpack.packb({"schema": 1, "pad": b"\x00" * MAX_PAYLOAD_BYTES})
    yield from HUGE_HEADERS
    yield DEEP
    for v in JUNK:
        yield msgpack.packb(v)


def _random_value(rng: random.Random, depth: int = 0) -> Any:
    """Any msgpack value: scalars of every type (NaN/±inf, huge and negative integers), nested
    lists and maps."""
    kind = rng.randrange(10 if depth < 2 else 7)
    if kind == 0:
        return None
    if kind == 1:
        return rng.random() < 0.5
    if kind == 2:
        return rng.choice([0, 1, -1, 2**63 - 1, 2**63, 2**64 - 1, -(2**63), rng.getrandbits(64)])
    if kind == 3:
        return rng.choice([*NON_FINITE, -0.0, 1e308, rng.uniform(-1e6, 1e6)])
    if kind == 4:
        return "".join(chr(rng.randrange(32, 0x2FFF)) for _ in range(rng.randrange(12)))
    if kind == 5:
        return rng.randbytes(rng.randrange(48))
    if kind == 6:
        return rng.choice(JUNK)
    if kind < 9:
        return [_random_value(rng, depth + 1) for _ in range(rng.randrange(4))]
    return {str(rng.randrange(100)): _random_value(rng, depth + 1) for _ in range(rng.randrange(4))}


def _random_array(rng: random.Random) -> bytes:
    """An array field: any length up to past the limit, values of any size with NaN/inf
    sprinkled in, sometimes a byte count that is not a whole number of float32."""
    n = rng.choice([rng.randrange(65), rng.randrange(4097), MAX_ARRAY_VALUES, MAX_ARRAY_VALUES + 1])
    a = np.random.default_rng(rng.getrandbits(32)).normal(size=n) * rng.choice([1.0, 1e3, 1e38])
    with np.errstate(over="ignore"):  # some overflow to ±inf: wanted
        a32 = a.astype("<f4")
    if n and rng.random() < 0.5:
        a32[rng.randrange(n)] = rng.choice(NON_FINITE)
    if rng.random() < 0.5:
        a32 = np.abs(a32)  # a plausible scan
    return a32.tobytes() + b"\x00" * rng.choice([0, 0, 0, 1, 2, 3])


def generated(cls: type[Message], *, seed: int, n: int) -> Iterator[bytes]:
    """``n`` payloads for ``cls`` from a seeded loop: random bytes, truncated, extended,
    overwritten or bit-flipped encodings, valid msgpack of the wrong shape (fields dropped,
    mistyped, non-finite, extra, odd arrays; the schema field included), any msgpack value,
    huge declared lengths."""
    rng = random.Random(seed)
    for _ in range(n):
        p = rng.choice(ENCODED[cls])
        kind = rng.randrange(8)
        if kind == 0:
            yield rng.randbytes(rng.randrange(512))
        elif kind == 1:
            yield p[: rng.randrange(len(p))]
        elif kind == 2:
            yield p + rng.randbytes(rng.randrange(1, 64))
        elif kind == 3:
            at, chunk = rng.randrange(len(p)), rng.randbytes(rng.randrange(1, 8))
            yield p[:at] + chunk + p[at + len(chunk) :]
        elif kind == 4:
            b = bytearray(p)
            for _ in range(rng.randrange(1, 5)):
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            yield bytes(b)
        elif kind == 5:
            yield msgpack.packb(_random_value(rng), use_bin_type=True)
        elif kind == 6:
            yield rng.choice(HUGE_HEADERS) + rng.randbytes(rng.randrange(32))
        else:
            obj = dict(rng.choice(OBJECTS[cls]))
            for _ in range(rng.randrange(1, 5)):
                name, op = rng.choice(list(obj) or ["schema"]), rng.randrange(6)
                if op == 0:
                    obj.pop(name, None)
                elif op == 1:
                    obj[name] = _random_value(rng)
                elif op == 2:
                    obj[name] = rng.choice(JUNK)
                elif op == 3:
                    obj[str(rng.randrange(1000))] = _random_value(rng)
                elif op == 4:
                    obj[name] = rng.choice(NON_FINITE)
                else:
                    obj[name] = _random_array(rng)
            yield msgpack.packb(obj, use_bin_type=True)


@pytest.mark.parametrize("cls", DECODERS, ids=lambda c: c.__name__)
def test_edge_cases_only_ever_raise_decode_error(cls: type[Message]) -> None:
    cases = list(edge_cases(cls))
    accepted = sum(_decode(cls, p) for p in cases)
    assert len(cases) > 100
    assert 1 <= accepted < len(cases) // 4  # at least the sample with an extra field


@pytest.mark.parametrize("cls", DECODERS, ids=lambda c: c.__name__)
def test_decoder_fuzz_seeded(cls: type[Message]) -> None:
    cases = accepted = 0
    for payload in generated(cls, seed=SEED, n=CASES):
        cases += 1
        accepted += _decode(cls, payload)
    assert cases == CASES
    assert accepted < cases // 4  # mostly rejected: the generator does make bad input


@pytest.mark.parametrize("cls", DECODERS, ids=lambda c: c.__name__)
def test_decoder_fuzz_hypothesis(cls: type[Message]) -> None:
    seen = {"cases": 0}

    @FUZZ
    @given(payloads(cls))
    def run(payload: bytes) -> None:
        seen["cases"] += 1
        _decode(cls, payload)

    run()
    assert seen["cases"] >= HYPOTHESIS_CASES


def test_every_non_finite_float_field_is_rejected() -> None:
    """NaN, inf and -inf in each float field of each message: rejected, naming the field (a
    nullable float accepts only nil for "no value")."""
    for cls in DECODERS:
        for obj in OBJECTS[cls]:
            for name, ann, *_ in cls._fields():
                if ann not in ("float", "float | None"):
                    continue
                for bad in NON_FINITE:
                    with pytest.raises(DecodeError, match=name):
                        cls.decode(msgpack.packb({**obj, name: bad}))


def test_known_decoder_bugs_stay_fixed() -> None:
    """Found by this fuzzer: schema ``true``/``1.0`` passed as version 1; NaN/inf inside Truth's
    and Telemetry's arrays passed; a Truth with more poses than velocities passed."""
    truth, tel = OBJECTS[type(SAMPLES[5])][0], OBJECTS[type(SAMPLES[4])][0]
    truth_cls, tel_cls = type(SAMPLES[5]), type(SAMPLES[4])
    for schema in (True, 1.0):
        with pytest.raises(DecodeError, match="schema"):
            Cmd.decode(msgpack.packb({**OBJECTS[Cmd][0], "schema": schema}))
    with pytest.raises(DecodeError, match="pose"):
        truth_cls.decode(msgpack.packb({**truth, "pose": np.full(12, np.nan, "<f4").tobytes()}))
    with pytest.raises(DecodeError, match="z_safe"):
        tel_cls.decode(msgpack.packb({**tel, "z_safe": np.array([0.0, np.inf], "<f4").tobytes()}))
    with pytest.raises(DecodeError, match="velocit"):
        truth_cls.decode(msgpack.packb({**truth, "velocity": np.zeros(2, "<f4").tobytes()}))


# --- the node boundary: a rejected message never moves a robot ---------------------------------


_Sample = FakeSample


def _is_cmd(payload: bytes) -> bool:
    try:
        Cmd.decode(payload)
    except DecodeError:
        return False
    return True


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> WorldNode:
    config = WorldNodeConfig(
        scenario=load_scenario("headon"),
        out_dir=tmp_path_factory.mktemp("fuzz-world"),
        session=SessionConfig(),  # never opened: the callbacks are called directly
    )
    return WorldNode(config)


def test_world_keeps_the_command_and_counts_a_rejected_cmd_vel(world: WorldNode) -> None:
    held = Cmd(t_s=0.0, tick=0, v_mps=0.1, omega_radps=0.2)
    world._live.add(1)
    key = KEYS.cmd_vel(1)

    for payload in generated(Cmd, seed=SEED + 1, n=CASES):
        world._cmds[0] = None  # robot 0: no command yet
        world._cmds[1] = held
        errors = world.episode.counters["decode_errors"]
        world._on_cmd(_Sample(key, payload))
        world._on_cmd(_Sample(KEYS.cmd_vel(0), payload))
        if _is_cmd(payload):
            continue
        assert world._cmds[1] is held and world._cmds[0] is None
        assert world.episode.counters["decode_errors"] == errors + 2
        cmds, _ = world._commands_for(0)
        assert np.isnan(cmds[0]).all()  # no command: the world stops robot 0
        assert tuple(cmds[1]) == (held.v_mps, held.omega_radps)


class _FakeRobot:
    def __init__(self) -> None:
        self.sent: list[Cmd] = []

    def send_cmd(self, cmd: Cmd) -> None:
        self.sent.append(cmd)

    def describe(self) -> dict[str, Any]:
        return {}


def test_hw_adapter_sends_nothing_to_the_robot_on_a_rejected_cmd_vel() -> None:
    node = HwNode(
        HwNodeConfig(robot_id=1, swarm_session=SessionConfig(), ros_session=SessionConfig())
    )
    robot = _FakeRobot()
    node._transport = robot

    for payload in generated(Cmd, seed=SEED + 2, n=CASES):
        sent, errors = len(robot.sent), node.counters["decode_errors"]
        node._on_cmd(_Sample(KEYS.cmd_vel(1), payload))
        if not _is_cmd(payload):
            assert len(robot.sent) == sent
            assert node.counters["decode_errors"] == errors + 1


def test_agent_never_steps_on_a_rejected_odometry() -> None:
    node = AgentNode(AgentNodeConfig(session=SessionConfig()))
    stored: list[Odom] = []
    on_sample = node._decoder(Odom.decode, stored.append, check=lambda _msg, _key: None)

    for payload in generated(Odom, seed=SEED + 3, n=CASES):
        n, errors = len(stored), node.decode_errors
        on_sample(_Sample(KEYS.odom(0), payload))  # type: ignore[arg-type]
        try:
            Odom.decode(payload)
        except DecodeError:
            assert len(stored) == n and node.decode_errors == errors + 1


# --- the hardware adapter's CDR input (ROS 2 messages from the robot) --------------------------

_CDR_CFG = MappingConfig()


def _scan_cdr(data: bytes) -> Any:
    scan, _ = mapping.scan_from_cdr(data, MappingState(), _CDR_CFG, receive_ns=1)
    return scan


def _odom_cdr(data: bytes) -> Any:
    odom, _ = mapping.odom_from_cdr(data, MappingState(), _CDR_CFG, receive_ns=1)
    return odom


CDR_DECODERS: dict[str, tuple[Callable[[bytes], Any], list[bytes]]] = {
    "scan": (
        _scan_cdr,
        [
            mapping.encode_cdr(laser_scan(np.linspace(0.1, 4.0, n)), mapping.LASER_SCAN)
            for n in (1, 5, 360)
        ],
    ),
    "odom": (
        _odom_cdr,
        [mapping.encode_cdr(odometry(x=1.0, yaw=0.5, v=0.1), mapping.ODOMETRY)],
    ),
    "twist_stamped": (
        lambda d: mapping.velocity_from_cdr(d, "twist_stamped"),
        [
            mapping.cmd_to_cdr(
                Cmd(t_s=0.0, tick=0, v_mps=0.1, omega_radps=0.5), _CDR_CFG, stamp_ns=10**18
            )
        ],
    ),
    "twist": (
        lambda d: mapping.velocity_from_cdr(d, "twist"),
        [
            mapping.cmd_to_cdr(
                Cmd(t_s=0.0, tick=0, v_mps=0.1, omega_radps=0.5),
                MappingConfig(cmd_type="twist"),
                stamp_ns=0,
            )
        ],
    ),
}


def _cdr_accepts(decode: Callable[[bytes], Any], data: bytes) -> bool:
    try:
        out = decode(data)
    except MappingError:
        return False
    if isinstance(out, Scan | Odom):
        _assert_valid(out)  # what the adapter publishes, the agent accepts
    else:
        assert all(math.isfinite(x) for x in out)
    return True


def _cdr_payloads(samples: list[bytes]) -> st.SearchStrategy[bytes]:
    sample = st.sampled_from(samples)
    return st.one_of(
        st.binary(max_size=512),
        st.binary(max_size=512).map(lambda b: b"\x00\x01\x00\x00" + b),  # a valid CDR header
        sample.flatmap(lambda p: st.integers(0, len(p) - 1).map(lambda k: p[:k])),
        st.tuples(sample, st.binary(min_size=1, max_size=64)).map(lambda t: t[0] + t[1]),
        st.tuples(sample, st.integers(4, 2048), st.binary(min_size=1, max_size=8)).map(
            lambda t: t[0][: t[1]] + t[2] + t[0][t[1] + len(t[2]) :]
        ),
        st.tuples(
            sample,
            st.sampled_from(["<f", "<d"]),
            st.integers(0, 512),
            st.sampled_from([*NON_FINITE, 1e-45, 3e38, -1.0, 0.0]),
        ).map(lambda t: _poke(t[0], t[1], t[2], t[3])),  # a float32/64 at an aligned offset
    )


def _poke(data: bytes, fmt: str, index: int, value: float) -> bytes:
    """``value`` packed as ``fmt`` at the index-th aligned slot (CDR aligns from byte 4)."""
    size = struct.calcsize(fmt)
    offset = 4 + size * index
    if offset + size > len(data):
        return data
    return data[:offset] + struct.pack(fmt, value) + data[offset + size :]


def _generated_cdr(samples: list[bytes], *, seed: int, n: int) -> Iterator[bytes]:
    """``n`` CDR payloads: random bytes (with and without a valid header), truncated, extended,
    overwritten and bit-flipped samples, a float32/64 (NaN, ±inf, tiny, huge) at an aligned
    offset, a huge sequence length at an aligned offset."""
    rng = random.Random(seed)
    for _ in range(n):
        p = rng.choice(samples)
        kind = rng.randrange(7)
        if kind == 0:
            yield rng.choice([b"", b"\x00\x01\x00\x00"]) + rng.randbytes(rng.randrange(512))
        elif kind == 1:
            yield p[: rng.randrange(len(p))]
        elif kind == 2:
            yield p + rng.randbytes(rng.randrange(1, 64))
        elif kind == 3:
            at, chunk = rng.randrange(4, len(p)), rng.randbytes(rng.randrange(1, 8))
            yield p[:at] + chunk + p[at + len(chunk) :]
        elif kind == 4:
            b = bytearray(p)
            for _ in range(rng.randrange(1, 5)):
                b[rng.randrange(4, len(b))] ^= 1 << rng.randrange(8)
            yield bytes(b)
        elif kind == 5:
            fmt = rng.choice(["<f", "<d"])
            value = rng.choice([*NON_FINITE, 1e-45, 3e38, -1.0, 0.0])
            yield _poke(p, fmt, rng.randrange(len(p) // struct.calcsize(fmt)), value)
        else:
            word = rng.choice([b"\xff\xff\xff\xff", b"\xff\xff\xff\x7f", b"\x00\x00\x01\x00"])
            at = 4 + 4 * rng.randrange((len(p) - 4) // 4)
            yield p[:at] + word + p[at + 4 :]


def _cdr_edge_cases(samples: list[bytes]) -> Iterator[bytes]:
    """Every truncation; every aligned 4-byte word set to a huge length, NaN, ±inf (float32)
    or its low half of a float64 NaN."""
    for p in samples:
        for k in range(len(p)):
            yield p[:k]
        for offset in range(4, len(p) - 3, 4):
            for word in (b"\xff\xff\xff\xff", b"\xff\xff\xff\x7f", b"\x00\x00\xc0\x7f"):
                yield p[:offset] + word + p[offset + 4 :]
            yield p[:offset] + b"\x00\x00\x80\x7f" + p[offset + 4 :]
            yield p[:offset] + b"\x00\x00\x80\xff" + p[offset + 4 :]


@pytest.mark.parametrize("name", list(CDR_DECODERS))
def test_cdr_decoder_fuzz(name: str) -> None:
    decode, samples = CDR_DECODERS[name]
    assert all(_cdr_accepts(decode, s) for s in samples)
    for data in _cdr_edge_cases(samples):
        _cdr_accepts(decode, data)
    cases = 0
    for data in _generated_cdr(samples, seed=SEED + 4, n=CASES):
        cases += 1
        _cdr_accepts(decode, data)
    assert cases == CASES
    seen = {"cases": 0}

    @FUZZ
    @given(_cdr_payloads(samples))
    def run(data: bytes) -> None:
        seen["cases"] += 1
        _cdr_accepts(decode, data)

    run()
    assert seen["cases"] >= HYPOTHESIS_CASES


def test_cdr_scan_with_non_finite_fields_is_rejected_or_valid() -> None:
    """NaN/inf in each float field of a LaserScan and an Odometry (built as messages, then
    serialized): rejected with a MappingError, or mapped to a valid message (NaN ranges are
    "no return")."""
    for field_name in ("angle_min", "angle_increment", "range_min", "range_max"):
        for bad in NON_FINITE:
            ros = laser_scan(np.ones(10))
            setattr(ros, field_name, bad)
            _cdr_accepts(_scan_cdr, mapping.encode_cdr(ros, mapping.LASER_SCAN))
    for bad in NON_FINITE:
        _cdr_accepts(_scan_cdr, mapping.encode_cdr(laser_scan([bad] * 10), mapping.LASER_SCAN))
    for bad in NON_FINITE:
        variants = [odometry(**{kwarg: bad}) for kwarg in ("x", "y", "v", "omega")]
        for i in range(4):
            q = [0.0, 0.0, 0.0, 1.0]
            q[i] = bad
            variants.append(odometry(quaternion=(q[0], q[1], q[2], q[3])))
        for ros in variants:
            assert not _cdr_accepts(_odom_cdr, mapping.encode_cdr(ros, mapping.ODOMETRY))
