"""The voxel grid the spatial affordance field lives on: bounds, resolution, index <-> world conversions."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afi_bt.types import FloatArray


class VoxelGrid:
    """An N x N x N grid of voxels spanning an axis-aligned box of the robot base frame.

    Voxel (i, j, k) is the cuboid `bounds_min_m + [i, j, k] * voxel_size_m` .. `+ voxel_size_m`; its centre has
    the (float) voxel index (i, j, k), so `world_to_voxel(voxel_to_world(idx)) == idx`. The box need not be a
    cube: the voxel size may differ per axis (anisotropic voxels), the count per axis is always N.

    Args:
        bounds_min_m: (3,) lower corner of the workspace box, m, base frame.
        bounds_max_m: (3,) upper corner, m; must exceed `bounds_min_m` on every axis.
        resolution: N, voxels per axis (at least 2).
    """

    def __init__(self, bounds_min_m: FloatArray, bounds_max_m: FloatArray, resolution: int) -> None:
        lo = np.asarray(bounds_min_m, dtype=np.float64).reshape(-1)
        hi = np.asarray(bounds_max_m, dtype=np.float64).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,):
            raise ValueError(f"grid bounds must be 3 numbers each, got {lo.tolist()} and {hi.tolist()}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise ValueError(
                f"grid bounds_max_m {hi.tolist()} must exceed bounds_min_m {lo.tolist()} on every axis; "
                "swap or widen them"
            )
        if isinstance(resolution, bool) or int(resolution) != resolution or resolution < 2:
            raise ValueError(f"grid resolution must be an integer >= 2, got {resolution!r}")
        self.bounds_min_m: FloatArray = lo
        self.bounds_max_m: FloatArray = hi
        self.resolution: int = int(resolution)
        self.voxel_size_m: FloatArray = (hi - lo) / self.resolution
        self._centres: NDArray[np.float32] | None = None

    def __repr__(self) -> str:
        lo = ", ".join(f"{v:.3f}" for v in self.bounds_min_m)
        hi = ", ".join(f"{v:.3f}" for v in self.bounds_max_m)
        return f"VoxelGrid([{lo}] .. [{hi}] m, {self.resolution}^3)"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, VoxelGrid):
            return NotImplemented
        return (
            self.resolution == other.resolution
            and np.array_equal(self.bounds_min_m, other.bounds_min_m)
            and np.array_equal(self.bounds_max_m, other.bounds_max_m)
        )

    def __hash__(self) -> int:
        return hash((self.resolution, tuple(self.bounds_min_m), tuple(self.bounds_max_m)))

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.resolution, self.resolution, self.resolution)

    def world_to_voxel(self, points_m: FloatArray) -> FloatArray:
        """Float voxel indices (..., 3) of points (..., 3) in m; voxel centres land on integers."""
        p = np.asarray(points_m, dtype=np.float64)
        return (p - self.bounds_min_m) / self.voxel_size_m - 0.5

    def voxel_to_world(self, idx: FloatArray) -> FloatArray:
        """Positions (..., 3) in m of (float or integer) voxel indices (..., 3)."""
        return self.bounds_min_m + (np.asarray(idx, dtype=np.float64) + 0.5) * self.voxel_size_m

    def axis_centres(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The voxel-centre coordinates along x, y and z, (N,) each, in m (the grid is their outer product)."""
        steps = np.arange(self.resolution, dtype=np.float64) + 0.5
        x, y, z = (self.bounds_min_m[a] + steps * self.voxel_size_m[a] for a in range(3))
        return x, y, z

    def centres(self) -> NDArray[np.float32]:
        """(N, N, N, 3) float32 voxel-centre positions in m, computed once and cached (treat as read-only)."""
        if self._centres is None:
            x, y, z = self.axis_centres()
            grid = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1).astype(np.float32)
            grid.flags.writeable = False
            self._centres = grid
        return self._centres

    def contains(self, points_m: FloatArray) -> NDArray[np.bool_]:
        """(...,) True where a point (..., 3) lies inside the closed box (NaN is never inside)."""
        p = np.asarray(points_m)
        inside = np.ones(p.shape[:-1], dtype=bool)
        # Per-axis columns: numpy is several times faster on (P,) arrays than on (P, 3) broadcasts.
        for axis in range(3):
            column = p[..., axis]
            inside &= (column >= self.bounds_min_m[axis]) & (column <= self.bounds_max_m[axis])
        return inside

    def flat_indices(self, points_m: FloatArray) -> NDArray[np.intp]:
        """Flat (C-order) indices of the voxels holding the points (P, 3) inside the box; outside points dropped.

        Points on the upper faces belong to the last voxel.
        """
        p = np.asarray(points_m).reshape(-1, 3)
        n = self.resolution
        inside = np.ones(len(p), dtype=bool)
        flat = np.zeros(len(p), dtype=np.intp)
        dtype = np.float32 if p.dtype == np.float32 else np.float64
        for axis in range(3):
            scaled = (p[:, axis] - dtype(self.bounds_min_m[axis])) * dtype(1.0 / self.voxel_size_m[axis])
            inside &= (scaled >= 0) & (scaled <= n)
            with np.errstate(invalid="ignore"):
                index = np.minimum(scaled.astype(np.intp), n - 1)
            flat *= n
            flat += index
        return flat[inside]

    def voxel_indices(self, points_m: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
        """Integer voxel (P, 3) holding each point (P, 3), and a (P,) mask of the points inside the box.

        Indices of outside points are clipped and must be ignored through the mask.
        """
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        inside = self.contains(p)
        scaled = (p - self.bounds_min_m) / self.voxel_size_m
        scaled = np.where(inside[:, None], scaled, 0.0)
        idx = np.clip(scaled.astype(np.intp), 0, self.resolution - 1)
        return idx, inside

    def occupancy(self, points_m: FloatArray) -> NDArray[np.bool_]:
        """(N, N, N) bool: True for every voxel that holds at least one of the points (P, 3)."""
        occ = np.zeros(self.resolution**3, dtype=bool)
        occ[self.flat_indices(points_m)] = True
        return occ.reshape(self.shape)

    def coarsened(self, factor: int) -> VoxelGrid:
        """The grid over the same box with ceil(N / factor) voxels per axis (itself when factor is 1)."""
        if isinstance(factor, bool) or int(factor) != factor or factor < 1:
            raise ValueError(f"coarsening factor must be an integer >= 1, got {factor!r}")
        if factor == 1:
            return self
        return VoxelGrid(self.bounds_min_m, self.bounds_max_m, max(2, math.ceil(self.resolution / factor)))

    def ball_slices(self, centre_m: FloatArray, radius_m: float) -> tuple[slice, slice, slice] | None:
        """Index box (as slices) of the voxels whose centres may lie within `radius_m` of `centre_m`.

        None when the ball misses the grid. Used to touch only a small crop around a point.
        """
        c = np.asarray(centre_m, dtype=np.float64).reshape(3)
        lo = np.ceil(self.world_to_voxel(c - radius_m)).astype(int)
        hi = np.floor(self.world_to_voxel(c + radius_m)).astype(int) + 1
        lo = np.clip(lo, 0, self.resolution)
        hi = np.clip(hi, 0, self.resolution)
        if np.any(hi <= lo):
            return None
        return (slice(lo[0], hi[0]), slice(lo[1], hi[1]), slice(lo[2], hi[2]))

    def as_dict(self) -> dict[str, Any]:
        """Bounds and resolution as plain numbers (for logs and recordings)."""
        return {
            "bounds_min_m": self.bounds_min_m.tolist(),
            "bounds_max_m": self.bounds_max_m.tolist(),
            "resolution": self.resolution,
        }
