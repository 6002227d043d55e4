"""The simulator's part of ``swarm report``: the LIDAR returns of a recorded run, which the
dashboards draw (``--lidar-of K``) but cannot cast, since they do not import the world."""

from __future__ import annotations

import numpy as np

from swarm.geometry import scan_points_world
from swarm.record import Record
from swarm.scenario import parse_scenario
from world.lidar import cast_scans
from world.obstacles import obstacle_radii
from world.sim import WorldModel


class RecordedScans:
    """The LIDAR returns of a run's robots, ray-cast again from its recorded ground truth: a
    :class:`dashboards.animation.ScanSource`.

    The record stores no scans, so they are cast anew with the scenario's sensor model from the
    recorded poses and obstacle centres, noise-free (the run's noise draws are not recorded):
    what a robot could see at that tick, not bit for bit what it was sent."""

    def __init__(self, record: Record) -> None:
        world = WorldModel(parse_scenario(record.scenario, source="record header"))
        self._model = world.lidar
        self._record = record
        self._radii_m = np.concatenate(
            [
                np.full(record.n_robots, world.scenario.robot.radius_m),
                obstacle_radii(world.obstacles),
            ]
        )
        self._arena = (world.arena_min_m, world.arena_max_m)

    def points_world(self, k: int, robot: int) -> np.ndarray:
        """(K, 2) world-frame returns of ``robot`` at record index ``k``."""
        if not 0 <= robot < self._record.n_robots:
            raise ValueError(
                f"robot {robot} is not in this run (robots 0 … {self._record.n_robots - 1})"
            )
        pose = self._record.pose[k, robot]
        if not np.isfinite(pose).all():
            return np.zeros((0, 2))
        centers = np.vstack([self._record.pose[k, :, :2], self._record.obstacles[k]])
        ok = np.isfinite(centers).all(axis=1)
        # The robot's own body is the only disc it does not see (its pose is row 0 below).
        owner = np.full(len(self._radii_m), -1)
        owner[robot] = 0
        ranges = cast_scans(
            self._model,
            poses=pose[None],
            circle_centers_m=centers[ok],
            circle_radii_m=self._radii_m[ok],
            owner=owner[ok],
            arena_min_m=self._arena[0],
            arena_max_m=self._arena[1],
        )[0]
        return scan_points_world(ranges, self._model, pose=pose)
