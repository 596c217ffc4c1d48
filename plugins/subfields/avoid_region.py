"""The avoid region subfield: repels from the objects an instruction says to avoid ("Avoid the black cup.")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from afi_bt.saf.distance import distance_to_points, linear_ramp
from afi_bt.saf.grid import VoxelGrid
from afi_bt.saf.scene import SceneGeometry


@dataclass
class AvoidRegionConfig:
    """Parameters of the avoid region subfield (V_avoid).

    Attributes:
        influence_radius_m: the cost falls linearly from 1 on the avoided object to 0 at this distance.
        phrases: which avoid phrases of the scene to repel from; empty means all of them.
    """

    influence_radius_m: float = 0.10
    phrases: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.influence_radius_m > 0:
            raise ValueError(f"influence_radius_m must be > 0 m, got {self.influence_radius_m}")
        self.phrases = tuple(self.phrases)


class AvoidRegion:
    """V_avoid: max over the avoided objects of a linear ramp of the distance to their points; 0 without any.

    Unlike obstacle avoidance it has no exemptions: an object the user named must be kept away from even
    when the EEF is already next to it.
    """

    def __init__(self, config: AvoidRegionConfig | None = None) -> None:
        self.config = config or AvoidRegionConfig()

    def compute(self, scene: SceneGeometry, grid: VoxelGrid) -> NDArray[np.float32]:
        cfg = self.config
        wanted = cfg.phrases or tuple(scene.avoid_points_m)
        clouds = [scene.avoid_points_m[p] for p in wanted if p in scene.avoid_points_m]
        clouds = [c for c in clouds if len(c)]
        if not clouds:
            return np.zeros(grid.shape, dtype=np.float32)
        # One transform of the union is the max over objects of the ramp (the ramp falls with distance).
        distance = distance_to_points(grid, np.concatenate(clouds), max_distance_m=cfg.influence_radius_m)
        return linear_ramp(distance, cfg.influence_radius_m)
