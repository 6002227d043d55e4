"""The rmw_zenoh wire, byte for byte, against ros2/rmw_zenoh docs/design.md and public hashes.

Expected strings are typed out here on purpose: they are the oracle (the design document's
examples and type hashes that ``ros2 topic info -v`` prints on Jazzy), not our key builders.
"""

from __future__ import annotations

import struct
import threading
import time

import pytest
import zenoh

from hw_adapter import mapping
from hw_adapter.rmw_zenoh import (
    ATTACHMENT_LEN,
    RELIABLE_QOS,
    SENSOR_DATA_QOS,
    Attachment,
    History,
    Qos,
    Reliability,
    RosZenohNode,
    dds_type_name,
    endpoint_token,
    fully_qualified_name,
    gid_of,
    node_token,
    normalize_namespace,
    topic_key,
    type_hash,
)
from swarm.messages import Cmd
from swarm.session import open_session, peer_config
from tests.integration.procs import endpoint, wait_until

pytestmark = pytest.mark.timeout(60)

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
TWIST_STAMPED_HASH = "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64"
TWIST_HASH = "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
LASER_SCAN_HASH = "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828"
ODOMETRY_HASH = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
ZID = "aac3178e146ba6f1fc6e6a4085e77f21"  # the session id of the design document's examples


# --- type names and hashes ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("ros_type", "expected"),
    [
        ("std_msgs/msg/String", STRING_HASH),  # quoted in rmw_zenoh's design.md
        ("geometry_msgs/msg/TwistStamped", TWIST_STAMPED_HASH),  # `ros2 topic info -v` output
        ("geometry_msgs/msg/Twist", TWIST_HASH),
        ("sensor_msgs/msg/LaserScan", LASER_SCAN_HASH),
        ("nav_msgs/msg/Odometry", ODOMETRY_HASH),
    ],
)
def test_rihs01_type_hash_of_jazzy_types(ros_type: str, expected: str) -> None:
    assert type_hash(ros_type) == expected


def test_dds_type_name() -> None:
    assert dds_type_name("geometry_msgs/msg/TwistStamped") == (
        "geometry_msgs::msg::dds_::TwistStamped_"
    )
    assert dds_type_name("std_msgs/msg/String") == "std_msgs::msg::dds_::String_"
    with pytest.raises(ValueError, match="package/msg/Name"):
        dds_type_name("TwistStamped")


# --- data key expressions ----------------------------------------------------------------------


def test_cmd_vel_key_for_twist_stamped_on_domain_0() -> None:
    key = topic_key(domain_id=0, topic="/cmd_vel", ros_type=mapping.TWIST_STAMPED)
    assert key == (
        "0/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/"
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64"
    )


def test_design_document_key_examples() -> None:
    assert topic_key(domain_id=0, topic="/chatter", ros_type="std_msgs/msg/String") == (
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    chatter = fully_qualified_name("chatter", namespace="/robot1")
    assert topic_key(domain_id=0, topic=chatter, ros_type="std_msgs/msg/String") == (
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )


def test_namespaced_and_other_domain_keys() -> None:
    scan = fully_qualified_name("scan", namespace="tb3_0")
    assert scan == "/tb3_0/scan"
    assert topic_key(domain_id=7, topic=scan, ros_type=mapping.LASER_SCAN) == (
        f"7/tb3_0/scan/sensor_msgs::msg::dds_::LaserScan_/{LASER_SCAN_HASH}"
    )
    assert fully_qualified_name("/odom", namespace="/tb3_0") == "/odom"  # absolute stays
    assert normalize_namespace("") == normalize_namespace("/") == "/"
    assert normalize_namespace("/a/b/") == "/a/b"
    for bad in ("1robot", "a b", "a//b"):
        with pytest.raises(ValueError):
            normalize_namespace(bad)
    with pytest.raises(ValueError, match="fully qualified"):
        topic_key(domain_id=0, topic="cmd_vel", ros_type=mapping.TWIST)


# --- liveliness tokens -------------------------------------------------------------------------


def test_qos_chunk() -> None:
    assert RELIABLE_QOS.keyexpr() == "::,10:,:,:,,"  # design.md: listener's subscription
    assert Qos(depth=7).keyexpr() == "::,7:,:,:,,"  # design.md: talker's publisher
    assert SENSOR_DATA_QOS.keyexpr() == "2::,5:,:,:,,"  # best effort, keep last 5
    assert Qos(depth=42).keyexpr() == "::,:,:,:,,"  # every component at rmw_zenoh's default
    assert Qos(history=History.KEEP_ALL, depth=10).keyexpr() == "::2,10:,:,:,,"
    assert Qos(reliability=Reliability.BEST_EFFORT, depth=1).keyexpr() == "2::,1:,:,:,,"


def test_design_document_token_examples() -> None:
    assert (
        node_token(domain_id=2, session_id=ZID, node_id=0, namespace="/", node_name="listener")
        == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    )
    sub = endpoint_token(
        kind="MS",
        domain_id=2,
        session_id=ZID,
        node_id=0,
        entity_id=10,
        namespace="/",
        node_name="listener",
        topic="/chatter",
        ros_type="std_msgs/msg/String",
        qos=Qos(depth=10),
    )
    assert sub == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
        "std_msgs::msg::dds_::String_/"
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,"
    )
    pub = endpoint_token(
        kind="MP",
        domain_id=2,
        session_id="8b20917502ee955ac4476e0266340d5c",
        node_id=0,
        entity_id=10,
        namespace="/",
        node_name="talker",
        topic="/chatter",
        ros_type="std_msgs/msg/String",
        qos=Qos(depth=7),
    )
    assert pub == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        "std_msgs::msg::dds_::String_/"
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
    )


def test_adapter_tokens_in_a_namespace() -> None:
    common = {"domain_id": 0, "session_id": ZID, "node_id": 0, "node_name": "safeswarm_hw"}
    assert node_token(namespace="/tb3_0", **common) == (
        f"@ros2_lv/0/{ZID}/0/0/NN/%/%tb3_0/safeswarm_hw"
    )
    scan = endpoint_token(
        kind="MS",
        entity_id=2,
        namespace="/tb3_0",
        topic="scan",
        ros_type=mapping.LASER_SCAN,
        qos=SENSOR_DATA_QOS,
        **common,
    )
    assert scan == (
        f"@ros2_lv/0/{ZID}/0/2/MS/%/%tb3_0/safeswarm_hw/%tb3_0%scan/"
        f"sensor_msgs::msg::dds_::LaserScan_/{LASER_SCAN_HASH}/2::,5:,:,:,,"
    )
    cmd = endpoint_token(
        kind="MP",
        entity_id=1,
        namespace="/tb3_0",
        topic="cmd_vel",
        ros_type=mapping.TWIST_STAMPED,
        qos=RELIABLE_QOS,
        **common,
    )
    assert cmd == (
        f"@ros2_lv/0/{ZID}/0/1/MP/%/%tb3_0/safeswarm_hw/%tb3_0%cmd_vel/"
        f"geometry_msgs::msg::dds_::TwistStamped_/{TWIST_STAMPED_HASH}/::,10:,:,:,,"
    )
    assert len(gid_of(cmd)) == 16 and gid_of(cmd) != gid_of(scan)


# --- attachment --------------------------------------------------------------------------------


def test_attachment_layout_is_33_bytes() -> None:
    gid = bytes(range(0xA0, 0xB0))
    att = Attachment(
        sequence_number=1, source_timestamp_ns=1_700_000_000_123_456_789, source_gid=gid
    )
    raw = att.encode()
    assert ATTACHMENT_LEN == 33 and len(raw) == 33
    assert raw[0:8] == (1).to_bytes(8, "little", signed=True)  # sequence number, int64 LE
    assert raw[8:16] == (1_700_000_000_123_456_789).to_bytes(8, "little", signed=True)
    assert raw[16] == 16  # GID length
    assert raw[17:33] == gid
    assert raw == bytes.fromhex(
        "0100000000000000" + struct.pack("<q", 1_700_000_000_123_456_789).hex() + "10" + gid.hex()
    )
    assert Attachment.decode(raw) == att
    negative = Attachment(sequence_number=-1, source_timestamp_ns=0, source_gid=gid)
    assert Attachment.decode(negative.encode()) == negative


@pytest.mark.parametrize(
    "raw",
    [b"", bytes(32), bytes(34), bytes(16) + b"\x0f" + bytes(16)],
    ids=["empty", "short", "long", "gid-length-15"],
)
def test_attachment_rejects_bad_bytes(raw: bytes) -> None:
    with pytest.raises(ValueError, match="attachment"):
        Attachment.decode(raw)


def test_cdr_header_of_a_published_command() -> None:
    cdr = mapping.cmd_to_cdr(
        Cmd(t_s=0.0, tick=0, v_mps=0.1, omega_radps=0.2),
        mapping.MappingConfig(),
        stamp_ns=1_700_000_000_500_000_000,
    )
    assert cdr[:4] == b"\x00\x01\x00\x00"  # CDR_LE encapsulation, options 0


# --- over a real Zenoh session pair ------------------------------------------------------------


def _sessions() -> tuple[zenoh.Session, zenoh.Session]:
    ep = endpoint()
    a = open_session(peer_config(listen=[ep]))
    b = open_session(peer_config(connect=[ep]))
    return a, b


def test_publisher_puts_cdr_with_attachment_and_tokens() -> None:
    a, b = _sessions()
    with a, b:
        got: list[zenoh.Sample] = []
        arrived = threading.Event()

        def on_sample(sample: zenoh.Sample) -> None:
            got.append(sample)
            if len(got) == 3:
                arrived.set()

        key = f"0/tb3_0/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/{TWIST_STAMPED_HASH}"
        b.declare_subscriber(key, on_sample)
        with RosZenohNode(a, name="safeswarm_hw", namespace="tb3_0") as node:
            pub = node.create_publisher("cmd_vel", mapping.TWIST_STAMPED, RELIABLE_QOS)
            sub = node.create_subscription("odom", mapping.ODOMETRY, RELIABLE_QOS, lambda *_: None)
            assert pub.key == key
            time.sleep(0.3)  # let the subscriber's interest reach the publisher
            before = time.time_ns()
            cdrs = [
                mapping.cmd_to_cdr(
                    Cmd(t_s=0.0, tick=i, v_mps=0.01 * i, omega_radps=0.0),
                    mapping.MappingConfig(),
                    stamp_ns=time.time_ns(),
                )
                for i in range(3)
            ]
            for cdr in cdrs:
                pub.publish(cdr)
            assert arrived.wait(5.0)
            after = time.time_ns()
            for i, sample in enumerate(got):
                assert sample.payload.to_bytes() == cdrs[i]
                assert sample.attachment is not None
                att = Attachment.decode(sample.attachment.to_bytes())
                assert att.sequence_number == i + 1
                assert before <= att.source_timestamp_ns <= after
                assert att.source_gid == pub.gid == gid_of(pub.token)
            zid = str(a.zid())
            tokens = sorted(str(r.ok.key_expr) for r in b.liveliness().get("@ros2_lv/0/**") if r.ok)
            assert tokens == sorted(
                [
                    f"@ros2_lv/0/{zid}/0/0/NN/%/%tb3_0/safeswarm_hw",
                    f"@ros2_lv/0/{zid}/0/1/MP/%/%tb3_0/safeswarm_hw/%tb3_0%cmd_vel/"
                    f"geometry_msgs::msg::dds_::TwistStamped_/{TWIST_STAMPED_HASH}/::,10:,:,:,,",
                    f"@ros2_lv/0/{zid}/0/2/MS/%/%tb3_0/safeswarm_hw/%tb3_0%odom/"
                    f"nav_msgs::msg::dds_::Odometry_/{ODOMETRY_HASH}/::,10:,:,:,,",
                ]
            )
            assert sub.token in tokens
        wait_until(
            lambda: [r for r in b.liveliness().get("@ros2_lv/0/**") if r.ok] == [],
            timeout_s=5.0,
            what="every token undeclared",
        )


def test_subscriber_delivers_payload_and_attachment() -> None:
    a, b = _sessions()
    with a, b:
        got: list[tuple[bytes, Attachment | None]] = []
        arrived = threading.Event()

        def on_msg(cdr: bytes, att: Attachment | None) -> None:
            got.append((cdr, att))
            if len(got) == 2:
                arrived.set()

        with RosZenohNode(a, name="listener") as node:
            sub = node.create_subscription("scan", mapping.LASER_SCAN, SENSOR_DATA_QOS, on_msg)
            scan = b.declare_publisher(sub.key)
            wait_until(lambda: scan.matching_status.matching, timeout_s=5.0, what="the subscriber")
            att = Attachment(sequence_number=5, source_timestamp_ns=123, source_gid=bytes(16))
            scan.put(b"\x00\x01\x00\x00abc", attachment=att.encode())
            scan.put(b"\x00\x01\x00\x00def")  # no attachment: delivered, counted
            assert arrived.wait(5.0)
        assert got == [(b"\x00\x01\x00\x00abc", att), (b"\x00\x01\x00\x00def", None)]
        assert sub.bad_attachments == 1
