"""A synthetic but realistic tabletop RGB-D frame (front camera, table, boxes, masks) for tests and benchmarks."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afi_bt.saf.grid import VoxelGrid
from afi_bt.types import FloatArray

#: A D435-like 640x480 colour-aligned depth camera.
D435_INTRINSICS: FloatArray = np.array([[615.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]])


def look_at_pose(eye_m: FloatArray, target_m: FloatArray) -> FloatArray:
    """(4, 4) camera-to-base pose of a camera at `eye_m` looking at `target_m`, OpenCV axes, base z up."""
    eye = np.asarray(eye_m, dtype=np.float64)
    forward = np.asarray(target_m, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-6:
        # Looking straight down (or up): let the image's "up" point along base -x instead of base z.
        right = np.cross(forward, [-1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, down, forward, eye
    return pose


@dataclass
class SyntheticFrame:
    """One rendered depth frame with per-object masks.

    Attributes:
        depth_m: (H, W) float32 depth along the optical axis, 0 where invalid.
        intrinsics: (3, 3) pinhole matrix.
        camera_to_base: (4, 4) camera pose in the base frame.
        masks: object name -> (H, W) bool mask of its visible pixels.
        boxes: object name -> ((3,) min corner, (3,) max corner) in m, the ground truth.
    """

    depth_m: NDArray[np.float32]
    intrinsics: FloatArray
    camera_to_base: FloatArray
    masks: dict[str, NDArray[np.bool_]] = field(default_factory=dict)
    boxes: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)


#: The default scene: a carrot, a pot and a black cup on a table whose top is the base frame's z = 0.
TABLETOP_BOXES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "carrot": ((0.35, 0.105, 0.0), (0.45, 0.135, 0.03)),
    "pot": ((0.30, -0.22, 0.0), (0.46, -0.06, 0.10)),
    "black cup": ((0.50, -0.03, 0.0), (0.56, 0.03, 0.09)),
}

#: A workspace box around the default scene, m.
TABLETOP_BOUNDS_M: tuple[tuple[float, float, float], tuple[float, float, float]] = (
    (0.05, -0.35, -0.02),
    (0.75, 0.35, 0.45),
)


def tabletop_grid(resolution: int) -> VoxelGrid:
    """The workspace grid of the default synthetic scene at `resolution`^3."""
    return VoxelGrid(np.array(TABLETOP_BOUNDS_M[0]), np.array(TABLETOP_BOUNDS_M[1]), resolution)


def render_tabletop(
    boxes: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] | None = None,
    eye_m: tuple[float, float, float] = (0.95, 0.0, 0.55),
    look_at_m: tuple[float, float, float] = (0.35, 0.0, 0.0),
    width: int = 640,
    height: int = 480,
    intrinsics: FloatArray | None = None,
    noise_std_m: float = 0.001,
    dropout: float = 0.01,
    seed: int = 0,
) -> SyntheticFrame:
    """Ray-cast a table (z = 0, x in [-0.2, 1.0], y in [-0.6, 0.6]), a floor 0.75 m below and boxes.

    Depth gets Gaussian noise and a fraction `dropout` of pixels read 0 (invalid), as a real sensor's would.
    """
    boxes = TABLETOP_BOXES if boxes is None else boxes
    k = D435_INTRINSICS if intrinsics is None else np.asarray(intrinsics, dtype=np.float64)
    pose = look_at_pose(np.asarray(eye_m, dtype=np.float64), np.asarray(look_at_m, dtype=np.float64))
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
    # The camera-frame ray has z = 1, so the ray parameter t is the depth along the optical axis.
    rays = rays_cam @ pose[:3, :3].T
    origin = pose[:3, 3]
    depth: NDArray[Any] = np.full((height, width), np.inf)
    owner: NDArray[Any] = np.full((height, width), -1, dtype=int)
    with np.errstate(divide="ignore", invalid="ignore"):
        for plane_z, extent in ((0.0, ((-0.2, 1.0), (-0.6, 0.6))), (-0.75, ((-5.0, 5.0), (-5.0, 5.0)))):
            t = (plane_z - origin[2]) / rays[..., 2]
            hit = origin[:2] + t[..., None] * rays[..., :2]
            ok = (t > 0) & (hit[..., 0] >= extent[0][0]) & (hit[..., 0] <= extent[0][1])
            ok &= (hit[..., 1] >= extent[1][0]) & (hit[..., 1] <= extent[1][1]) & (t < depth)
            depth = np.where(ok, t, depth)
            owner = np.where(ok, -1, owner)
        names = list(boxes)
        for number, name in enumerate(names):
            lo, hi = (np.asarray(c, dtype=np.float64) for c in boxes[name])
            t1 = (lo - origin) / rays
            t2 = (hi - origin) / rays
            t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
            t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
            ok = (t_near <= t_far) & (t_near > 0) & (t_near < depth)
            depth = np.where(ok, t_near, depth)
            owner = np.where(ok, number, owner)
    rng = np.random.default_rng(seed)
    depth = depth + rng.normal(0.0, noise_std_m, depth.shape)
    depth[~np.isfinite(depth) | (rng.random(depth.shape) < dropout)] = 0.0
    masks = {name: owner == number for number, name in enumerate(names)}
    box_arrays = {name: (np.asarray(lo, float), np.asarray(hi, float)) for name, (lo, hi) in boxes.items()}
    return SyntheticFrame(depth.astype(np.float32), k, pose, masks, box_arrays)
