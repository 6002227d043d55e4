"""The rmw_zenoh wire, spoken directly over a Zenoh session (no ROS 2 installation needed).

Follows ros2/rmw_zenoh ``docs/design.md`` (the Jazzy ``rmw_zenoh_cpp``):

* **Data key expression** of a topic: ``<domain_id>/<fully qualified name without the leading
  slash>/<DDS type name>/<type hash>``, e.g.
  ``0/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/RIHS01_5f0f…6f64``. The DDS type name
  of ``pkg/msg/Name`` is ``pkg::msg::dds_::Name_``; the type hash is the REP-2011 ``RIHS01_``
  hash of the type description, which rosbags computes for the Jazzy typestore.
* **Payload**: the CDR serialized message (4-byte encapsulation header, little endian).
* **Attachment** of every publication, 33 bytes: the sequence number (int64, little endian),
  the source timestamp (int64 ns since the UNIX epoch, little endian), the length of the
  publisher GID as one byte (always 16), the 16 GID bytes.
* **Liveliness tokens** (what ``ros2 node list`` / ``ros2 topic list`` read), in the hermetic
  admin space ``@ros2_lv``:
  node: ``@ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node>``;
  publisher (MP) / subscription (MS): ``…/<node_id>/<entity_id>/<MP|MS>/<enclave>/<namespace>/
  <node>/<topic>/<DDS type name>/<type hash>/<qos>`` where names are "mangled" (each ``/``
  replaced by ``%``; an empty namespace or enclave is ``%``) and ``<qos>`` is rmw_zenoh's
  compact form ``rel:dur:hist,depth:deadline_s,ns:lifespan_s,ns:liveliness,lease_s,lease_ns``
  with every component that equals rmw_zenoh's default (RELIABLE, VOLATILE, KEEP_LAST, 42,
  infinite durations, AUTOMATIC) left empty: reliable keep-last-10 is ``::,10:,:,:,,``.

Two choices the document leaves open: the session id is the Zenoh session id as Zenoh prints
it, and an entity's GID is the first 16 bytes of the SHA-256 of its liveliness key expression
(rmw_zenoh_cpp hashes the same string with XXH3-128; peers treat the GID as opaque).
"""

from __future__ import annotations

import hashlib
import re
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import zenoh

from hw_adapter.mapping import jazzy_typestore

ADMIN_SPACE = "@ros2_lv"
GID_LEN = 16
ATTACHMENT_LEN = 8 + 8 + 1 + GID_LEN  # 33
_ATTACHMENT = struct.Struct(f"<qqB{GID_LEN}s")

_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"
_NAMESPACE_RE = re.compile(rf"^/$|^(/{_TOKEN})+$")
_NODE_RE = re.compile(rf"^{_TOKEN}$")
_TOPIC_RE = re.compile(rf"^/?{_TOKEN}(/{_TOKEN})*$")
_ROS_TYPE_RE = re.compile(rf"^{_TOKEN}/(msg|srv)/{_TOKEN}$")


class Reliability(IntEnum):  # rmw_qos_reliability_policy_e
    RELIABLE = 1
    BEST_EFFORT = 2


class Durability(IntEnum):  # rmw_qos_durability_policy_e
    TRANSIENT_LOCAL = 1
    VOLATILE = 2


class History(IntEnum):  # rmw_qos_history_policy_e
    KEEP_LAST = 1
    KEEP_ALL = 2


RMW_ZENOH_DEFAULT_DEPTH = 42


@dataclass(frozen=True)
class Qos:
    """The QoS an endpoint advertises (deadline, lifespan and liveliness: the defaults)."""

    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE
    history: History = History.KEEP_LAST
    depth: int = 10

    def __post_init__(self) -> None:
        if self.depth < 0:
            raise ValueError(f"depth: must be ≥ 0, got {self.depth}")
        if self.durability is Durability.TRANSIENT_LOCAL:
            raise ValueError("durability TRANSIENT_LOCAL is not supported by this adapter")

    def keyexpr(self) -> str:
        """rmw_zenoh's compact QoS chunk of a liveliness token (defaults left empty)."""
        rel = "" if self.reliability is Reliability.RELIABLE else str(int(self.reliability))
        dur = "" if self.durability is Durability.VOLATILE else str(int(self.durability))
        hist = "" if self.history is History.KEEP_LAST else str(int(self.history))
        depth = "" if self.depth == RMW_ZENOH_DEFAULT_DEPTH else str(self.depth)
        return f"{rel}:{dur}:{hist},{depth}:,:,:,,"


SENSOR_DATA_QOS = Qos(reliability=Reliability.BEST_EFFORT, depth=5)  # rclcpp's SensorDataQoS
RELIABLE_QOS = Qos(reliability=Reliability.RELIABLE, depth=10)


# --- names -------------------------------------------------------------------------------------


def normalize_namespace(namespace: str) -> str:
    """``""``/``"/"`` → ``"/"``; ``"tb3_0"`` → ``"/tb3_0"``; validated as a ROS namespace."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else "/"
    if not _NAMESPACE_RE.match(ns):
        raise ValueError(f"ROS namespace {namespace!r}: tokens of letters, digits and '_' only")
    return ns


def validate_node_name(name: str) -> str:
    if not _NODE_RE.match(name):
        raise ValueError(f"node name {name!r}: letters, digits and '_' only")
    return name


def fully_qualified_name(name: str, *, namespace: str = "/") -> str:
    """The fully qualified name of a topic: relative names are resolved in ``namespace``."""
    if not _TOPIC_RE.match(name):
        raise ValueError(f"topic name {name!r}: tokens of letters, digits and '_' only")
    if name.startswith("/"):
        return name
    ns = normalize_namespace(namespace)
    return f"{ns.rstrip('/')}/{name}"


def mangle(name: str) -> str:
    """A name as one key-expression chunk: every ``/`` replaced by ``%``."""
    return name.replace("/", "%")


def dds_type_name(ros_type: str) -> str:
    """``geometry_msgs/msg/TwistStamped`` → ``geometry_msgs::msg::dds_::TwistStamped_``."""
    if not _ROS_TYPE_RE.match(ros_type):
        raise ValueError(f"ROS type {ros_type!r}: expected package/msg/Name")
    package, kind, name = ros_type.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def type_hash(ros_type: str) -> str:
    """The REP-2011 type hash (``RIHS01_<sha256 hex>``) of a Jazzy message type."""
    return str(jazzy_typestore().hash_rihs01(ros_type))


def topic_key(*, domain_id: int, topic: str, ros_type: str) -> str:
    """The data key expression of a fully qualified ``topic`` carrying ``ros_type``."""
    if not topic.startswith("/"):
        raise ValueError(f"topic {topic!r}: expected a fully qualified name (leading '/')")
    if domain_id < 0:
        raise ValueError(f"domain id: must be ≥ 0, got {domain_id}")
    return f"{domain_id}/{topic[1:]}/{dds_type_name(ros_type)}/{type_hash(ros_type)}"


def node_token(
    *,
    domain_id: int,
    session_id: str,
    node_id: int,
    namespace: str,
    node_name: str,
    enclave: str = "/",
) -> str:
    """The liveliness key expression of a node (entity kind ``NN``)."""
    validate_node_name(node_name)
    return "/".join(
        (
            ADMIN_SPACE,
            str(domain_id),
            session_id,
            str(node_id),
            str(node_id),
            "NN",
            mangle(enclave) or "%",
            mangle(normalize_namespace(namespace)),
            node_name,
        )
    )


def endpoint_token(
    *,
    kind: str,
    domain_id: int,
    session_id: str,
    node_id: int,
    entity_id: int,
    namespace: str,
    node_name: str,
    topic: str,
    ros_type: str,
    qos: Qos,
    enclave: str = "/",
) -> str:
    """The liveliness key expression of a publisher (``MP``) or subscription (``MS``)."""
    if kind not in ("MP", "MS"):
        raise ValueError(f"entity kind {kind!r}: expected MP or MS")
    node = node_token(
        domain_id=domain_id,
        session_id=session_id,
        node_id=node_id,
        namespace=namespace,
        node_name=node_name,
        enclave=enclave,
    ).split("/")
    node[4], node[5] = str(entity_id), kind
    return "/".join(
        (
            *node,
            mangle(fully_qualified_name(topic, namespace=namespace)),
            dds_type_name(ros_type),
            type_hash(ros_type),
            qos.keyexpr(),
        )
    )


def gid_of(token: str) -> bytes:
    """The 16-byte GID of the entity whose liveliness key expression is ``token``."""
    return hashlib.sha256(token.encode()).digest()[:GID_LEN]


# --- attachment --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Attachment:
    sequence_number: int  # int64, counts the publisher's messages from 1
    source_timestamp_ns: int  # int64, ns since the UNIX epoch
    source_gid: bytes  # the publisher's GID, 16 bytes

    def __post_init__(self) -> None:
        if len(self.source_gid) != GID_LEN:
            raise ValueError(f"source_gid: {len(self.source_gid)} bytes, expected {GID_LEN}")
        for name in ("sequence_number", "source_timestamp_ns"):
            if not -(2**63) <= getattr(self, name) < 2**63:
                raise ValueError(f"{name}: does not fit an int64")

    def encode(self) -> bytes:
        return _ATTACHMENT.pack(
            self.sequence_number, self.source_timestamp_ns, GID_LEN, self.source_gid
        )

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> Attachment:
        raw = bytes(data)
        if len(raw) != ATTACHMENT_LEN:
            raise ValueError(f"attachment: {len(raw)} bytes, expected {ATTACHMENT_LEN}")
        seq, stamp, gid_len, gid = _ATTACHMENT.unpack(raw)
        if gid_len != GID_LEN:
            raise ValueError(f"attachment: GID length {gid_len}, expected {GID_LEN}")
        return cls(sequence_number=seq, source_timestamp_ns=stamp, source_gid=gid)


# --- endpoints over a Zenoh session ------------------------------------------------------------


class RosZenohPublisher:
    """A ROS 2 publisher on the rmw_zenoh wire: CDR payload + attachment, MP token."""

    def __init__(self, session: zenoh.Session, *, key: str, token: str, qos: Qos) -> None:
        self.key = key
        self.token = token
        self.gid = gid_of(token)
        self._seq = 0
        reliable = qos.reliability is Reliability.RELIABLE
        self._pub = session.declare_publisher(
            key,
            reliability=zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT,
            congestion_control=(
                zenoh.CongestionControl.BLOCK
                if reliable and qos.history is History.KEEP_ALL
                else zenoh.CongestionControl.DROP
            ),
        )
        self._token = session.liveliness().declare_token(token)

    def publish(self, cdr: bytes, *, timestamp_ns: int | None = None) -> Attachment:
        """Put one serialized message; returns the attachment it carried."""
        self._seq += 1
        att = Attachment(
            sequence_number=self._seq,
            source_timestamp_ns=time.time_ns() if timestamp_ns is None else timestamp_ns,
            source_gid=self.gid,
        )
        self._pub.put(cdr, attachment=att.encode())
        return att

    def close(self) -> None:
        self._token.undeclare()
        self._pub.undeclare()


class RosZenohSubscriber:
    """A ROS 2 subscription on the rmw_zenoh wire: calls ``callback(cdr, attachment)``.

    A sample without a valid attachment is still delivered (with ``None``) and counted."""

    def __init__(
        self,
        session: zenoh.Session,
        *,
        key: str,
        token: str,
        callback: Callable[[bytes, Attachment | None], None],
    ) -> None:
        self.key = key
        self.token = token
        self.gid = gid_of(token)
        self.bad_attachments = 0
        self._callback = callback
        self._sub = session.declare_subscriber(key, self._on_sample)
        self._token = session.liveliness().declare_token(token)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        att: Attachment | None = None
        if sample.attachment is not None:
            try:
                att = Attachment.decode(sample.attachment.to_bytes())
            except ValueError:
                self.bad_attachments += 1
        else:
            self.bad_attachments += 1
        self._callback(sample.payload.to_bytes(), att)

    def close(self) -> None:
        self._token.undeclare()
        self._sub.undeclare()


class RosZenohNode:
    """A ROS 2 node on the rmw_zenoh wire: its NN token and the endpoints it creates."""

    def __init__(
        self,
        session: zenoh.Session,
        *,
        name: str,
        namespace: str = "/",
        domain_id: int = 0,
        enclave: str = "/",
        node_id: int = 0,
    ) -> None:
        self.session = session
        self.name = name
        self.namespace = normalize_namespace(namespace)
        self.domain_id = domain_id
        self.enclave = enclave
        self.node_id = node_id
        self.session_id = str(session.zid())
        self.token = node_token(
            domain_id=domain_id,
            session_id=self.session_id,
            node_id=node_id,
            namespace=self.namespace,
            node_name=name,
            enclave=enclave,
        )
        self._next_entity_id = node_id + 1
        self._endpoints: list[RosZenohPublisher | RosZenohSubscriber] = []
        self._token = session.liveliness().declare_token(self.token)

    def _names(self, kind: str, topic: str, ros_type: str, qos: Qos) -> tuple[str, str]:
        fq = fully_qualified_name(topic, namespace=self.namespace)
        token = endpoint_token(
            kind=kind,
            domain_id=self.domain_id,
            session_id=self.session_id,
            node_id=self.node_id,
            entity_id=self._next_entity_id,
            namespace=self.namespace,
            node_name=self.name,
            topic=fq,
            ros_type=ros_type,
            qos=qos,
            enclave=self.enclave,
        )
        self._next_entity_id += 1
        return topic_key(domain_id=self.domain_id, topic=fq, ros_type=ros_type), token

    def create_publisher(self, topic: str, ros_type: str, qos: Qos) -> RosZenohPublisher:
        key, token = self._names("MP", topic, ros_type, qos)
        pub = RosZenohPublisher(self.session, key=key, token=token, qos=qos)
        self._endpoints.append(pub)
        return pub

    def create_subscription(
        self,
        topic: str,
        ros_type: str,
        qos: Qos,
        callback: Callable[[bytes, Attachment | None], None],
    ) -> RosZenohSubscriber:
        key, token = self._names("MS", topic, ros_type, qos)
        sub = RosZenohSubscriber(self.session, key=key, token=token, callback=callback)
        self._endpoints.append(sub)
        return sub

    def close(self) -> None:
        for endpoint in reversed(self._endpoints):
            endpoint.close()
        self._endpoints.clear()
        self._token.undeclare()

    def __enter__(self) -> RosZenohNode:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
