"""The target guidance subfield: cost grows with the distance from the stage target's centroid."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from afi_bt.saf.distance import distance_to_point, max_distance_to_point
from afi_bt.saf.grid import VoxelGrid
from afi_bt.saf.scene import SceneGeometry


@dataclass
class TargetGuidanceConfig:
    """Parameters of the target guidance subfield (V_target).

    Attributes:
        saturation_distance_m: distance from the target centroid at which the cost reaches 1 and stays; None
            normalises by the largest distance on the grid (cost 1 only at the farthest corner).
        when_no_target: what to do when the target was not seen: "ones" returns a flat all-ones cost (no
            attraction; the fused field then follows the other subfields), "error" raises ValueError.
    """

    saturation_distance_m: float | None = None
    when_no_target: Literal["ones", "error"] = "ones"

    def __post_init__(self) -> None:
        if self.saturation_distance_m is not None and not self.saturation_distance_m > 0:
            raise ValueError(
                f"saturation_distance_m must be > 0 m or null, got {self.saturation_distance_m}; "
                "use null to normalise by the grid"
            )
        if self.when_no_target not in ("ones", "error"):
            raise ValueError(f"when_no_target must be 'ones' or 'error', got {self.when_no_target!r}")


class TargetGuidance:
    """V_target: Euclidean distance of each voxel centre to the target centroid, normalised to [0, 1].

    The paper's "distance transform" of the centroid: the EDT of a single occupied point is exactly this
    distance, so it is computed in closed form (separable squares), which is exact and cheap.
    """

    def __init__(self, config: TargetGuidanceConfig | None = None) -> None:
        self.config = config or TargetGuidanceConfig()

    def compute(self, scene: SceneGeometry, grid: VoxelGrid) -> NDArray[np.float32]:
        centroid = scene.target_centroid_m
        if centroid is None:
            if self.config.when_no_target == "error":
                raise ValueError(
                    "target guidance: no target points in the scene (the target was not segmented)"
                )
            return np.ones(grid.shape, dtype=np.float32)
        distance = distance_to_point(grid, centroid)
        scale = self.config.saturation_distance_m or max_distance_to_point(grid, centroid)
        distance *= np.float32(1.0 / max(scale, 1e-9))
        return np.minimum(distance, 1.0, out=distance)
