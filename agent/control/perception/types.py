"""The perception state and what :func:`~agent.control.perception.update` reports."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from agent.control.perception.kernel import freeze

_T = TypeVar("_T")

EMPTY_POINTS = freeze(np.zeros((0, 2)))
NO_SEGMENTS = freeze(np.zeros(0, dtype=np.bool_))


class ScanRejected(ValueError):  # noqa: N818 (the name the callers know)
    """A scan (or its odometry) cannot be used; the message says why. The caller counts it."""


@dataclass(frozen=True)
class Track:
    """One tracked robot. ``x_world`` = [px, py, vx, vy, ax, ay] (m, m/s, m/s²), world frame."""

    id: int
    x_world: np.ndarray  # (6,) read-only
    cov_world: np.ndarray  # (6, 6) read-only, covariance of x_world
    last_seen_t_s: float  # stamp of the last scan with a detection associated (s)
    hits: int  # scans with an associated detection, the first one included
    misses: int  # consecutive scans without one (0 right after a hit)

    @property
    def p_world(self) -> np.ndarray:
        return self.x_world[0:2]

    @property
    def v_world(self) -> np.ndarray:
        return self.x_world[2:4]

    @property
    def a_world(self) -> np.ndarray:
        return self.x_world[4:6]


@dataclass(frozen=True)
class PerceptionState:
    tracks: tuple[Track, ...]  # ordered by id
    next_id: int  # id of the next new track
    last_t_s: float | None  # stamp of the last accepted scan (s); tracks are at this time
    static_points_world: np.ndarray  # (K, 2) read-only, world frame (m)
    # Per segment of the last scan (segment_kernel's order): whether it is a robot detection
    # that a track holds. Mode vision's obstacle tracker leaves these to the robot tracks.
    robot_segments: np.ndarray = field(default_factory=lambda: NO_SEGMENTS, compare=False)
    # The tracks stacked for the kernels (see :func:`stacks`) when update() made this state
    # (its tracks hold row views of them); None otherwise (the stacks are then built).
    _stacked: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = field(
        default=None, init=False, repr=False, compare=False
    )


@dataclass(frozen=True)
class PerceptionDiag:
    """Counts of one :func:`~agent.control.perception.update`, for telemetry."""

    returns: int  # valid returns in the scan
    segments: int  # segments of the returns
    detections: int  # segments accepted as robots
    rejected: int  # robot candidates (size and chord plausible) whose circle fit was rejected
    associated: int  # detections matched to an existing track
    new: int  # tracks started
    dropped: int  # tracks deleted (unseen for longer than max_coast_s, phantoms, overflowed)
    overflow: int  # detections that found no room (max_tracks): their points became static
    static_points: int  # static points kept


_NO_X = freeze(np.zeros((0, 6)))
_NO_P = freeze(np.zeros((0, 6, 6)))
_NO_LAST = freeze(np.zeros(0))
_NO_COUNTS = freeze(np.zeros((2, 0), dtype=np.int64))


def stacks(state: PerceptionState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The tracks' states (T, 6), covariances (T, 6, 6), last-seen stamps (T,) and
    [hits, misses] (2, T), as the kernels take them."""
    if state._stacked is not None:
        return state._stacked
    tracks = state.tracks
    if not tracks:
        return _NO_X, _NO_P, _NO_LAST, _NO_COUNTS
    X = np.array([tr.x_world for tr in tracks], dtype=np.float64)
    P = np.array([tr.cov_world for tr in tracks], dtype=np.float64)
    last_seen = np.array([tr.last_seen_t_s for tr in tracks], dtype=np.float64)
    counts = np.array([[tr.hits for tr in tracks], [tr.misses for tr in tracks]], dtype=np.int64)
    return X, P, last_seen, counts


_new_object = object.__new__
_set_attr = object.__setattr__


def build(cls: type[_T], attrs: dict[str, Any]) -> _T:
    """``cls(**attrs)`` for a frozen dataclass of this module, with the instance dictionary set
    at once: the frozen ``__init__`` sets each field with its own ``object.__setattr__``, which
    with ten tracks was most of update()'s Python time. ``attrs`` holds every field (also the
    ``init=False`` ones); the result is the same object (same class, same fields)."""
    obj = _new_object(cls)
    _set_attr(obj, "__dict__", attrs)
    return obj


def make_tracks(
    ids: list[int],
    X: np.ndarray,
    P: np.ndarray,
    *,
    last_seen: list[float],
    hits: list[int],
    misses: list[int],
) -> list[Track]:
    """``Track(ids[i], X[i], P[i], last_seen[i], hits[i], misses[i])`` for every i, built as
    :func:`build` does (written out: this is the loop it is for)."""
    out: list[Track] = []
    for tid, x, p, last, h, m in zip(ids, X, P, last_seen, hits, misses, strict=True):
        tr = _new_object(Track)
        _set_attr(
            tr,
            "__dict__",
            {
                "id": tid,
                "x_world": x,
                "cov_world": p,
                "last_seen_t_s": last,
                "hits": h,
                "misses": m,
            },
        )
        out.append(tr)
    return out


def next_state(
    state: PerceptionState,
    t_s: float,
    *,
    tracks: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    static_world: np.ndarray,
    robot_segments: np.ndarray = NO_SEGMENTS,
) -> PerceptionState:
    """The state after a scan at ``t_s`` from the kernel's tracks (X, P, meta, last seen; see
    :func:`agent.control.perception.tracking.filter_kernel`); new tracks get the next ids."""
    X, P, meta, last_seen = tracks
    freeze(X)  # the tracks hold read-only views
    freeze(P)
    freeze(last_seen)
    src, hits, misses = meta.tolist()
    old = state.tracks
    next_id = state.next_id
    ids: list[int] = []
    for s in src:
        if s >= 0:
            ids.append(old[s].id)
        else:
            ids.append(next_id)
            next_id += 1
    out = make_tracks(ids, X, P, last_seen=last_seen.tolist(), hits=hits, misses=misses)
    # The tracks hold row views of the stacks; meta[1:] is [hits, misses].
    return build(
        PerceptionState,
        {
            "tracks": tuple(out),
            "next_id": next_id,
            "last_t_s": t_s,
            "static_points_world": freeze(static_world),
            "robot_segments": freeze(robot_segments),
            "_stacked": (X, P, last_seen, freeze(meta)[1:]),
        },
    )
