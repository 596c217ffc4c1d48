"""The spatial affordance field: fusion of subfields, smoothing, normalisation, and batched trilinear queries."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from afi_bt.saf.grid import VoxelGrid
from afi_bt.types import FloatArray

if TYPE_CHECKING:
    from afi_bt.interfaces import AffordanceSubfield
    from afi_bt.saf.scene import SceneGeometry

#: Cost of a point outside the grid: the largest a normalised field can give.
OUTSIDE_COST = 1.0
#: Gaussian kernels are cut at this many sigmas (the weight beyond is below 0.3 %).
GAUSSIAN_TRUNCATE_SIGMAS = 3.0


class AffordanceField:
    """A cost over the workspace, lower = better, queried by trilinear interpolation between voxel centres.

    Between the outermost voxel centres and the box faces the value of the nearest centre holds; points
    outside the box (or NaN) cost `OUTSIDE_COST` (1.0), the maximum of a normalised field.

    Args:
        grid: the voxel grid.
        cost_vox: (N, N, N) cost per voxel (stored as float32).
    """

    def __init__(self, grid: VoxelGrid, cost_vox: NDArray[np.floating]) -> None:
        cost = np.ascontiguousarray(cost_vox, dtype=np.float32)
        if cost.shape != grid.shape:
            raise ValueError(f"cost_vox has shape {cost.shape}, the grid is {grid.shape}")
        self.grid = grid
        self.cost_vox: NDArray[np.float32] = cost
        self._flat = cost.reshape(-1)

    def __repr__(self) -> str:
        return f"AffordanceField({self.grid!r}, cost {float(self.cost_vox.min()):.3f}..{float(self.cost_vox.max()):.3f})"

    def query(self, points_m: FloatArray) -> NDArray[np.float64]:
        """Cost at points (..., 3) in m, shape (...,): trilinear inside the box, 1.0 outside."""
        p = np.asarray(points_m, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise ValueError(f"query points must have a last axis of 3, got shape {p.shape}")
        lead = p.shape[:-1]
        p = p.reshape(-1, 3)
        grid = self.grid
        n = grid.resolution
        inside = grid.contains(p)
        # Column by column: numpy is several times faster on (P,) arrays than on (P, 3) broadcasts.
        base = np.zeros(len(p), dtype=np.intp)
        frac = []
        for axis in range(3):
            f = (p[:, axis] - grid.bounds_min_m[axis]) * (1.0 / grid.voxel_size_m[axis]) - 0.5
            f[~inside] = 0.0
            np.clip(f, 0.0, n - 1.0, out=f)
            i0 = np.minimum(f.astype(np.intp), n - 2)
            frac.append(f - i0)
            base *= n
            base += i0
        c = self._flat
        tx, ty, tz = frac
        sy, sx = n, n * n
        # Interpolate along z, then y, then x: 8 gathers, 7 lerps, all on (P,) arrays.
        c00 = c[base] + tz * (c[base + 1] - c[base])
        c01 = c[base + sy] + tz * (c[base + sy + 1] - c[base + sy])
        c10 = c[base + sx] + tz * (c[base + sx + 1] - c[base + sx])
        c11 = c[base + sx + sy] + tz * (c[base + sx + sy + 1] - c[base + sx + sy])
        c0 = c00 + ty * (c01 - c00)
        c1 = c10 + ty * (c11 - c10)
        out = c0 + tx * (c1 - c0)
        out[~inside] = OUTSIDE_COST
        return out.reshape(lead)

    def argmin_position_m(self) -> FloatArray:
        """Centre (3,) of the lowest-cost voxel, m (the first one in C order on ties)."""
        idx = np.unravel_index(int(np.argmin(self.cost_vox)), self.grid.shape)
        return self.grid.voxel_to_world(np.array(idx))


def resample(values: NDArray[np.floating], source: VoxelGrid, target: VoxelGrid) -> NDArray[np.float32]:
    """Trilinearly resample a voxel array from `source` to the centres of `target` (nearest value past the
    outermost source centres). Separable: one linear pass per axis, so a 50^3 -> 100^3 upsampling costs three
    vectorised passes instead of 8 gathers per output voxel."""
    out = np.asarray(values, dtype=np.float32)
    if source == target:
        return out
    # Last axis first: the passes then grow the array in the order that measured fastest here.
    for axis in (2, 1, 0):
        dst = target.axis_centres()[axis]
        f = (dst - source.bounds_min_m[axis]) / source.voxel_size_m[axis] - 0.5
        np.clip(f, 0.0, source.resolution - 1.0, out=f)
        i0 = np.minimum(f.astype(np.intp), source.resolution - 2)
        w = (f - i0).astype(np.float32)
        shape = [1, 1, 1]
        shape[axis] = -1
        w = w.reshape(shape)
        lo = np.take(out, i0, axis=axis)
        hi = np.take(out, i0 + 1, axis=axis)
        hi -= lo
        hi *= w
        lo += hi
        out = lo
    return out


def _normalise_inplace(values: NDArray[np.float32]) -> NDArray[np.float32]:
    lo = float(values.min())
    hi = float(values.max())
    if not np.isfinite(lo) or not np.isfinite(hi):
        raise ValueError("the fused affordance field holds NaN or inf; a subfield returned non-finite costs")
    if hi - lo <= 1e-12:
        # A flat field expresses no preference; zero (the best cost) everywhere says so without dividing by 0.
        values.fill(0.0)
        return values
    values -= np.float32(lo)
    values *= np.float32(1.0 / (hi - lo))
    return values


def _fuse_raw(
    grid: VoxelGrid, weighted_costs: Sequence[tuple[float, NDArray[np.floating]]], smoothing_sigma_vox: float
) -> NDArray[np.float32]:
    if len(weighted_costs) == 0:
        raise ValueError("fusing an affordance field needs at least one (weight, cost) subfield")
    if not np.isfinite(smoothing_sigma_vox) or smoothing_sigma_vox < 0:
        raise ValueError(f"smoothing_sigma_vox must be >= 0 voxels, got {smoothing_sigma_vox}")
    total = np.zeros(grid.shape, dtype=np.float32)
    for number, (weight, cost) in enumerate(weighted_costs):
        if np.shape(cost) != grid.shape:
            raise ValueError(f"subfield {number} has shape {np.shape(cost)}, the grid is {grid.shape}")
        if not np.isfinite(weight):
            raise ValueError(f"subfield {number} has a non-finite weight {weight}")
        if weight == 0:
            continue
        total += np.float32(weight) * np.asarray(cost, dtype=np.float32)
    if smoothing_sigma_vox > 0:
        total = ndimage.gaussian_filter(
            total, smoothing_sigma_vox, mode="nearest", truncate=GAUSSIAN_TRUNCATE_SIGMAS, output=np.float32
        )
    return total


def fuse_subfields(
    grid: VoxelGrid,
    weighted_costs: Sequence[tuple[float, NDArray[np.floating]]],
    smoothing_sigma_vox: float,
) -> AffordanceField:
    """V_SAF = normalise(G_sigma * sum_i w_i V_i): the paper's weighted fusion, Gaussian smoothing, min-max to [0, 1].

    Args:
        grid: the grid every cost lives on.
        weighted_costs: (weight, (N, N, N) cost) pairs, e.g. [(w_target, V_target), (w_obst, V_obst)].
        smoothing_sigma_vox: Gaussian sigma in voxels of `grid` (0 = no smoothing); borders repeat the edge.

    A field that comes out flat (all voxels equal) is returned as all zeros: no preference anywhere.
    """
    total = _fuse_raw(grid, weighted_costs, smoothing_sigma_vox)
    return AffordanceField(grid, _normalise_inplace(total))


def auto_coarse_factor(grid: VoxelGrid, smoothing_sigma_vox: float) -> int:
    """The compute-grid decimation `build_saf` uses by default: 2 when the smoothing allows it, else 1.

    A Gaussian of sigma >= 2 voxels passes less than 1 % of the amplitude at the Nyquist frequency of a grid
    twice as coarse (exp(-2 pi^2 sigma^2 / 16) = 0.7 % at sigma 2), so the smoothed field is represented on
    the coarse grid with no visible loss and trilinear upsampling restores the full grid.
    """
    return 2 if smoothing_sigma_vox >= 2.0 and grid.resolution >= 16 else 1


def build_saf(
    scene: SceneGeometry,
    grid: VoxelGrid,
    subfields: Sequence[tuple[float, AffordanceSubfield]],
    smoothing_sigma_vox: float,
    coarse_factor: int | None = None,
) -> AffordanceField:
    """Build the spatial affordance field of one scene on `grid`: compute each subfield, fuse, smooth, normalise.

    Args:
        scene: the point clouds and EEF position.
        grid: the output grid (its resolution is the one queries see).
        subfields: (weight, subfield) pairs; each subfield's `compute(scene, grid)` returns an (N, N, N) cost.
        smoothing_sigma_vox: Gaussian sigma in voxels of `grid`.
        coarse_factor: evaluate the subfields and the smoothing on a grid this many times coarser over the
            same box (sigma scaled to match), then upsample trilinearly to `grid` and normalise there. None
            picks `auto_coarse_factor` (2 when sigma >= 2 voxels); 1 computes everything on `grid` directly.
            The tests bound the difference between the two.
    """
    factor = auto_coarse_factor(grid, smoothing_sigma_vox) if coarse_factor is None else coarse_factor
    compute_grid = grid.coarsened(factor)
    weighted = []
    for weight, sub in subfields:
        cost = sub.compute(scene, compute_grid)
        if np.shape(cost) != compute_grid.shape:
            raise ValueError(
                f"subfield {type(sub).__name__} returned shape {np.shape(cost)} on a {compute_grid.shape} grid; "
                "compute() must return one cost per voxel of the grid it is given"
            )
        weighted.append((float(weight), cost))
    sigma = smoothing_sigma_vox * compute_grid.resolution / grid.resolution
    total = _fuse_raw(compute_grid, weighted, sigma)
    if compute_grid != grid:
        total = resample(total, compute_grid, grid)
    return AffordanceField(grid, _normalise_inplace(total))
