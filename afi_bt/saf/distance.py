"""Distance fields on a voxel grid (to a point, to a point cloud, bounded) and the ramps subfields build from them."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from afi_bt.saf.grid import VoxelGrid
from afi_bt.types import FloatArray


def distance_to_point(grid: VoxelGrid, point_m: FloatArray) -> NDArray[np.float32]:
    """(N, N, N) float32 Euclidean distance, m, from every voxel centre to one point (closed form, separable)."""
    p = np.asarray(point_m, dtype=np.float64).reshape(3)
    x, y, z = grid.axis_centres()
    dx2 = ((x - p[0]) ** 2).astype(np.float32)
    dy2 = ((y - p[1]) ** 2).astype(np.float32)
    dz2 = ((z - p[2]) ** 2).astype(np.float32)
    out = dx2[:, None, None] + dy2[None, :, None]
    out = out + dz2[None, None, :]
    return np.sqrt(out, out=out)


def max_distance_to_point(grid: VoxelGrid, point_m: FloatArray) -> float:
    """The largest voxel-centre distance to `point_m` on the grid, m (attained at one of the corner voxels)."""
    p = np.asarray(point_m, dtype=np.float64).reshape(3)
    x, y, z = grid.axis_centres()
    far = [max(abs(a[0] - c), abs(a[-1] - c)) for a, c in zip((x, y, z), p, strict=True)]
    return float(np.sqrt(np.sum(np.square(far))))


def distance_to_points(
    grid: VoxelGrid, points_m: FloatArray, max_distance_m: float | None = None
) -> NDArray[np.float32]:
    """(N, N, N) float32 distance, m, from every voxel centre to the nearest voxel that holds a point.

    An exact Euclidean distance transform of the occupancy (voxel centre to voxel centre, anisotropic voxels
    honoured). With `max_distance_m`, only the box around the occupied voxels grown by that distance is
    transformed, which is exact there; everything outside gets +inf (it is farther than `max_distance_m`).
    With no point inside the grid the whole field is +inf.
    """
    occupied = grid.occupancy(points_m)
    out = np.full(grid.shape, np.inf, dtype=np.float32)
    # The occupied index range per axis from projections: much cheaper than np.nonzero over the volume.
    spans = []
    for axis in range(3):
        others = tuple(a for a in range(3) if a != axis)
        hit = np.flatnonzero(occupied.any(axis=others))
        if hit.size == 0:
            return out
        spans.append((int(hit[0]), int(hit[-1])))
    if max_distance_m is None:
        crop: tuple[slice, ...] = (slice(None),) * 3
    else:
        pad = np.ceil(max_distance_m / grid.voxel_size_m).astype(int) + 1
        crop = tuple(
            slice(max(0, lo - int(pad[a])), min(grid.resolution, hi + int(pad[a]) + 1))
            for a, (lo, hi) in enumerate(spans)
        )
    sub = occupied[crop]
    out[crop] = ndimage.distance_transform_edt(~sub, sampling=grid.voxel_size_m).astype(np.float32)
    return out


def linear_ramp(distance_m: NDArray[np.float32], radius_m: float) -> NDArray[np.float32]:
    """Cost 1 at distance 0 falling linearly to 0 at `radius_m` and beyond (inf -> 0), float32."""
    if radius_m <= 0:
        return (distance_m <= 0).astype(np.float32)
    out = np.multiply(distance_m, np.float32(-1.0 / radius_m), dtype=np.float32)
    out += np.float32(1.0)
    return np.clip(out, 0.0, 1.0, out=out)


def ball_mask_apply(
    values: NDArray[np.float32], grid: VoxelGrid, centre_m: FloatArray, radius_m: float, fill: float
) -> None:
    """Set `values` (N, N, N) to `fill` at every voxel whose centre lies within `radius_m` of `centre_m`.

    Works on the small index box around the ball only, in place.
    """
    box = grid.ball_slices(centre_m, radius_m)
    if box is None:
        return
    x, y, z = grid.axis_centres()
    c = np.asarray(centre_m, dtype=np.float64).reshape(3)
    d2 = (
        ((x[box[0]] - c[0]) ** 2)[:, None, None]
        + ((y[box[1]] - c[1]) ** 2)[None, :, None]
        + ((z[box[2]] - c[2]) ** 2)[None, None, :]
    )
    values[box][d2 <= radius_m**2] = fill
