"""The obstacle avoidance subfield: high on and near scene points, exempt around the EEF and the target."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from afi_bt.saf.distance import ball_mask_apply, distance_to_points, linear_ramp
from afi_bt.saf.grid import VoxelGrid
from afi_bt.saf.scene import SceneGeometry


@dataclass
class ObstacleAvoidanceConfig:
    """Parameters of the obstacle avoidance subfield (V_obst).

    Attributes:
        influence_radius_m: the cost falls linearly from 1 on an occupied voxel to 0 at this distance from
            the nearest scene point.
        eef_exempt_radius_m: no obstacle cost within this distance of the EEF (the paper's first exemption:
            the gripper and what it touches must not repel the gripper itself); 0 disables it.
        target_buffer_m: no obstacle cost within this distance of any target point (the paper's second
            exemption: the approach to a grasp or a placement must stay allowed); 0 disables it.
        min_obstacle_height_m: scene points below this base-frame height are not obstacles (set it to the
            table top plus a margin to ignore the table); null keeps every point, the table included.
    """

    influence_radius_m: float = 0.05
    eef_exempt_radius_m: float = 0.08
    target_buffer_m: float = 0.05
    min_obstacle_height_m: float | None = None

    def __post_init__(self) -> None:
        if not self.influence_radius_m > 0:
            raise ValueError(f"influence_radius_m must be > 0 m, got {self.influence_radius_m}")
        for name in ("eef_exempt_radius_m", "target_buffer_m"):
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0 m (0 disables the exemption), got {value}")
        if self.min_obstacle_height_m is not None and not np.isfinite(self.min_obstacle_height_m):
            raise ValueError(
                f"min_obstacle_height_m must be a finite height in m or null, got {self.min_obstacle_height_m}"
            )


class ObstacleAvoidance:
    """V_obst: a linear ramp of the distance to the nearest scene point, with the EEF and target exemptions.

    The table is a scene point like any other. By default it stays an obstacle: away from the target the EEF
    should not skim the table top, and the target buffer opens the table around the target, so a grasp (or a
    placement) that must come within centimetres of the table is still low-cost there. Set
    `min_obstacle_height_m` to table height + margin to drop the table altogether.

    The distance transform runs only on the box around the scene points grown by the influence radius
    (exact there; everything beyond is farther than the radius and costs 0).
    """

    def __init__(self, config: ObstacleAvoidanceConfig | None = None) -> None:
        self.config = config or ObstacleAvoidanceConfig()

    def compute(self, scene: SceneGeometry, grid: VoxelGrid) -> NDArray[np.float32]:
        cfg = self.config
        points = scene.scene_points_m
        if cfg.min_obstacle_height_m is not None:
            points = points[points[:, 2] >= cfg.min_obstacle_height_m]
        distance = distance_to_points(grid, points, max_distance_m=cfg.influence_radius_m)
        cost = linear_ramp(distance, cfg.influence_radius_m)
        if cfg.target_buffer_m > 0 and len(scene.target_points_m):
            near_target = distance_to_points(grid, scene.target_points_m, max_distance_m=cfg.target_buffer_m)
            cost[near_target <= cfg.target_buffer_m] = 0.0
        if cfg.eef_exempt_radius_m > 0 and scene.eef_position_m is not None:
            ball_mask_apply(cost, grid, scene.eef_position_m, cfg.eef_exempt_radius_m, fill=0.0)
        return cost
