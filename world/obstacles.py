"""Scripted circular obstacles: static discs, or discs that walk a polyline at constant speed.

Obstacles are not agents: they do not react to anything, and their motion is a pure function of
time, so the world can evaluate them at any tick without keeping state. Pure code: no I/O, no
clock.

Motion of one obstacle (arc length s = speed_mps · t_s, measured from waypoint 0):

- ``speed_mps == 0`` or a single waypoint: it sits on waypoint 0 forever, velocity 0.
- ``loop=False``: it walks waypoint 0 → 1 → … → K−1 and stops there (velocity 0 from then on).
- ``loop=True``: it walks the closed polygon 0 → 1 → … → K−1 → 0 and repeats it forever.

Zero-length segments (repeated waypoints) are skipped; while moving, |velocity| = speed_mps.
Before t = 0 every obstacle is at waypoint 0 with velocity 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)  # eq=False: field-wise == on an ndarray field is ambiguous
class ObstaclePath:
    radius_m: float  # disc radius, > 0
    waypoints_m: np.ndarray  # (K, 2) world-frame [x_m, y_m]; K = 1 for a static obstacle
    speed_mps: float  # constant walking speed along the path, ≥ 0 (0 = static)
    loop: bool  # True: repeat the closed polygon; False: stop at the last waypoint

    def __post_init__(self) -> None:
        if not (_is_real(self.radius_m) and math.isfinite(self.radius_m) and self.radius_m > 0):
            raise ValueError(f"radius_m: must be a finite number > 0, got {self.radius_m!r}")
        try:
            waypoints = np.array(self.waypoints_m, dtype=np.float64)  # a private copy
        except (TypeError, ValueError) as err:
            raise ValueError(f"waypoints_m: not an array of numbers ({err})") from None
        if waypoints.ndim != 2 or waypoints.shape[0] < 1 or waypoints.shape[1] != 2:
            raise ValueError(
                f"waypoints_m: expected shape (K, 2) with K ≥ 1, got {waypoints.shape}"
            )
        if not np.isfinite(waypoints).all():
            raise ValueError("waypoints_m: must be finite")
        waypoints.flags.writeable = False
        object.__setattr__(self, "waypoints_m", waypoints)
        if not (_is_real(self.speed_mps) and math.isfinite(self.speed_mps) and self.speed_mps >= 0):
            raise ValueError(f"speed_mps: must be a finite number ≥ 0, got {self.speed_mps!r}")
        if self.speed_mps > 0 and waypoints.shape[0] < 2:
            raise ValueError(
                "speed_mps: a moving obstacle (speed_mps > 0) needs at least 2 waypoints in "
                f"waypoints_m, got {waypoints.shape[0]}"
            )
        if not isinstance(self.loop, (bool, np.bool_)):
            raise ValueError(f"loop: must be a bool, got {self.loop!r}")


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _state_of(path: ObstaclePath, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position (2,) and velocity (2,) of one obstacle at time ``t_s``."""
    waypoints = path.waypoints_m
    start = waypoints[0].copy()
    still = np.zeros(2)
    if path.speed_mps == 0.0 or t_s < 0.0:
        return start, still
    vertices = np.vstack([waypoints, waypoints[:1]]) if path.loop else waypoints
    segments = np.diff(vertices, axis=0)  # (S, 2)
    lengths_m = np.hypot(segments[:, 0], segments[:, 1])  # (S,)
    moving = lengths_m > 0.0
    if not moving.any():  # every waypoint is the same point
        return start, still
    segments, lengths_m, origins = segments[moving], lengths_m[moving], vertices[:-1][moving]
    ends_m = np.cumsum(lengths_m)  # arc length at the end of each segment
    total_m = float(ends_m[-1])
    s_m = path.speed_mps * t_s
    if path.loop:
        s_m = math.fmod(s_m, total_m)
    elif s_m >= total_m:
        return waypoints[-1].copy(), still
    # The segment being walked: the first one that ends after s (at a vertex, the next one).
    k = min(int(np.searchsorted(ends_m, s_m, side="right")), len(lengths_m) - 1)
    start_m = float(ends_m[k - 1]) if k > 0 else 0.0
    along_m = min(max(s_m - start_m, 0.0), float(lengths_m[k]))
    direction = segments[k] / lengths_m[k]
    position = origins[k] + along_m * direction
    return position, path.speed_mps * direction


def obstacle_states(paths: Sequence[ObstaclePath], t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of every obstacle at time ``t_s`` (seconds since the start).

    Returns:
        ``(positions_m, velocities_mps)``, each an (M, 2) float64 array in the world frame, one row
        per path in the order given (M = len(paths), possibly 0).

    Raises:
        ValueError: if ``t_s`` is not finite.
    """
    if not math.isfinite(t_s):
        raise ValueError(f"t_s: must be finite, got {t_s!r}")
    positions_m = np.zeros((len(paths), 2))
    velocities_mps = np.zeros((len(paths), 2))
    for i, path in enumerate(paths):
        positions_m[i], velocities_mps[i] = _state_of(path, float(t_s))
    return positions_m, velocities_mps


def obstacle_radii(paths: Sequence[ObstaclePath]) -> np.ndarray:
    """Radius of every obstacle, (M,) float64 metres, in the order given."""
    return np.array([path.radius_m for path in paths], dtype=np.float64).reshape(len(paths))
