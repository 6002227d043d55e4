"""Zenoh session configuration for the three roles we use, and opening with a clear error.

* ``router``: an embedded router (a Python session in Zenoh ``router`` mode) listening on
  explicit endpoints — what ``swarm run`` and ``swarm router`` start.
* ``client``: connects to a router; ``connect/timeout_ms`` makes it wait for a router that is
  not up yet (compose starts everything at once) and fail with a clear error after that.
* ``peer``: listens and/or connects directly, no router.

Multicast scouting is off by default everywhere (explicit endpoints only); every session is
opened with :func:`open_session` and closed by its ``with`` block.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field

import zenoh

EXIT_NO_ROUTER = 3
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_CONNECT_TIMEOUT_MS = 10_000


class SessionError(RuntimeError):
    """A Zenoh session could not be opened (e.g. the router cannot be reached)."""


@dataclass(frozen=True)
class SessionConfig:
    mode: str = "client"  # "router" | "client" | "peer"
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    listen: tuple[str, ...] = ()
    connect_timeout_ms: int = DEFAULT_CONNECT_TIMEOUT_MS
    multicast_scouting: bool = False
    extra: dict[str, str] = field(default_factory=dict)  # json5 path → json5 value

    def __post_init__(self) -> None:
        if self.mode not in ("router", "client", "peer"):
            raise ValueError(f"session mode {self.mode!r} is not router, client or peer")
        for ep in (*self.connect, *self.listen):
            if "/" not in ep:
                raise ValueError(f"endpoint {ep!r} is not of the form proto/host:port")

    def to_zenoh(self) -> zenoh.Config:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.mode != "router":
            conf.insert_json5("connect/timeout_ms", json.dumps(self.connect_timeout_ms))
        for path, value in self.extra.items():
            conf.insert_json5(path, value)
        return conf


def router_config(listen: Sequence[str]) -> SessionConfig:
    return SessionConfig(mode="router", listen=tuple(listen), connect=())


def client_config(
    connect: Sequence[str], *, timeout_ms: int = DEFAULT_CONNECT_TIMEOUT_MS
) -> SessionConfig:
    return SessionConfig(mode="client", connect=tuple(connect), connect_timeout_ms=timeout_ms)


def peer_config(*, listen: Sequence[str] = (), connect: Sequence[str] = ()) -> SessionConfig:
    return SessionConfig(mode="peer", listen=tuple(listen), connect=tuple(connect))


def open_session(config: SessionConfig) -> zenoh.Session:
    """Open a session; raise :class:`SessionError` naming the endpoints when it cannot."""
    try:
        return zenoh.open(config.to_zenoh())
    except zenoh.ZError as exc:
        where = ", ".join(config.connect or config.listen)
        raise SessionError(
            f"cannot open a Zenoh {config.mode} session ({where}): {str(exc).split(' at ')[0]}"
        ) from None
