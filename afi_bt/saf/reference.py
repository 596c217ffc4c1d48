"""The straightforward VoxPoser-style SAF construction, kept as the baseline the fast build is benchmarked against."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from afi_bt.saf.field import AffordanceField
from afi_bt.saf.grid import VoxelGrid
from afi_bt.saf.scene import backproject_depth
from afi_bt.types import FloatArray


def _normalise(values: NDArray[np.floating]) -> NDArray[np.float64]:
    lo, hi = float(values.min()), float(values.max())
    if hi - lo <= 1e-12:
        return np.zeros_like(values, dtype=np.float64)
    return np.asarray((values - lo) / (hi - lo), dtype=np.float64)


def build_reference_saf(
    depth_m: NDArray[np.floating],
    intrinsics: FloatArray,
    camera_to_base: FloatArray,
    target_mask: NDArray[np.bool_],
    grid: VoxelGrid,
    obstacle_sigma_vox: float = 10.0,
    target_weight: float = 2.0,
    obstacle_weight: float = 1.0,
) -> AffordanceField:
    """The SAF as VoxPoser's planner builds its cost map, from the raw frame, with no shortcuts.

    Every pixel back-projected; the target and scene points voxelised; the target map turned into the
    distance to the nearest target voxel by scipy's EDT and min-max normalised; the obstacle occupancy blurred
    by a Gaussian of sigma 10 voxels (scipy's defaults: truncate 4, reflect) and normalised; the weighted sum
    (VoxPoser's weights 2 and 1) normalised again. No EEF or target exemptions: that is VoxPoser's field, not
    the paper's, and only serves as the timing baseline.
    """
    scene = backproject_depth(depth_m, intrinsics, camera_to_base, stride=1)
    target = backproject_depth(depth_m, intrinsics, camera_to_base, mask=target_mask, stride=1)
    target_map = grid.occupancy(target)
    obstacle_map = grid.occupancy(scene).astype(np.float64)
    target_cost = _normalise(ndimage.distance_transform_edt(~target_map))
    obstacle_cost = _normalise(ndimage.gaussian_filter(obstacle_map, sigma=obstacle_sigma_vox))
    cost = _normalise(target_weight * target_cost + obstacle_weight * obstacle_cost)
    return AffordanceField(grid, cost)
