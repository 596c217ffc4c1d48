"""Scene geometry for the SAF: depth back-projection into the base frame, and the point clouds of one frame."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from afi_bt.types import FloatArray


@lru_cache(maxsize=16)
def _pixel_rays(
    height: int, width: int, stride: int, fx: float, fy: float, cx: float, cy: float
) -> tuple[NDArray[np.float32], NDArray[np.float32], tuple[slice, slice]]:
    """Per-pixel (x/z, y/z) of the camera ray through each sampled pixel centre (OpenCV convention)."""
    v, u = np.mgrid[0:height:stride, 0:width:stride]
    ray_x = ((u - cx) / fx).astype(np.float32)
    ray_y = ((v - cy) / fy).astype(np.float32)
    ray_x.flags.writeable = False
    ray_y.flags.writeable = False
    return ray_x, ray_y, (slice(0, height, stride), slice(0, width, stride))


def backproject_depth(
    depth_m: NDArray[np.floating],
    intrinsics: FloatArray,
    camera_to_base: FloatArray,
    mask: NDArray[np.bool_] | None = None,
    min_depth_m: float = 0.05,
    max_depth_m: float = 3.0,
    stride: int = 1,
) -> NDArray[np.float32]:
    """Back-project a depth image into (P, 3) float32 points in the robot base frame, m.

    Pinhole model, OpenCV axes: pixel (u, v) at depth z (along the optical axis) is the camera-frame point
    ((u - cx) z / fx, (v - cy) z / fy, z); `camera_to_base` maps it into the base frame. Pixels with invalid
    depth (0, NaN, inf, outside [min_depth_m, max_depth_m]) or False in `mask` are dropped.

    Args:
        depth_m: (H, W) depth along the optical axis, m.
        intrinsics: (3, 3) K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], pixels.
        camera_to_base: (4, 4) pose of the camera (OpenCV axes) in the base frame.
        mask: optional (H, W) bool; only True pixels are kept.
        min_depth_m: nearer depths are treated as invalid (sensor minimum range).
        max_depth_m: farther depths are treated as invalid.
        stride: keep every `stride`-th pixel in u and v (2 keeps a quarter of the pixels).
    """
    depth = np.asarray(depth_m)
    if depth.ndim != 2:
        raise ValueError(f"depth_m must be an (H, W) image, got shape {depth.shape}")
    if isinstance(stride, bool) or int(stride) != stride or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    k = np.asarray(intrinsics, dtype=np.float64)
    pose = np.asarray(camera_to_base, dtype=np.float64)
    if k.shape != (3, 3) or pose.shape != (4, 4):
        raise ValueError(
            f"intrinsics must be (3, 3) and camera_to_base (4, 4), got {k.shape} and {pose.shape}"
        )
    if mask is not None and np.shape(mask) != depth.shape:
        raise ValueError(f"mask shape {np.shape(mask)} does not match depth shape {depth.shape}")
    height, width = depth.shape
    ray_x, ray_y, window = _pixel_rays(
        height, width, int(stride), float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
    )
    z = depth[window]
    # NaN compares False, so this one test also drops NaN and inf.
    keep = (z >= min_depth_m) & (z <= max_depth_m)
    if mask is not None:
        keep &= np.asarray(mask, dtype=bool)[window]
    flat = np.flatnonzero(keep)
    zs = z.reshape(-1)[flat].astype(np.float32)
    rotation = pose[:3, :3].astype(np.float32)
    # base = R @ (z * [rx, ry, 1]) + t, written column by column to stay on the (P,) arrays.
    xs = ray_x.reshape(-1)[flat] * zs
    ys = ray_y.reshape(-1)[flat] * zs
    points = np.empty((flat.size, 3), dtype=np.float32)
    for row in range(3):
        points[:, row] = (
            rotation[row, 0] * xs + rotation[row, 1] * ys + rotation[row, 2] * zs + np.float32(pose[row, 3])
        )
    return points


@dataclass
class SceneGeometry:
    """The point clouds one SAF is built from, all in the robot base frame, m.

    Attributes:
        scene_points_m: (P, 3) every valid point of the frame (the obstacles, the table, the target too).
        target_points_m: (T, 3) points of the current stage's target object (T may be 0: not seen).
        eef_position_m: (3,) tool-centre point now, or None if unknown (then no EEF exemption applies).
        avoid_points_m: avoid phrase ("black cup") -> (A, 3) points of that object.
    """

    scene_points_m: NDArray[np.float32]
    target_points_m: NDArray[np.float32]
    eef_position_m: FloatArray | None = None
    avoid_points_m: dict[str, NDArray[np.float32]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.scene_points_m = _as_points(self.scene_points_m, "scene_points_m")
        self.target_points_m = _as_points(self.target_points_m, "target_points_m")
        self.avoid_points_m = {
            k: _as_points(v, f"avoid_points_m[{k!r}]") for k, v in self.avoid_points_m.items()
        }
        if self.eef_position_m is not None:
            eef = np.asarray(self.eef_position_m, dtype=np.float64).reshape(-1)
            if eef.shape != (3,):
                raise ValueError(
                    f"eef_position_m must be 3 numbers, got shape {np.shape(self.eef_position_m)}"
                )
            self.eef_position_m = eef

    @property
    def target_centroid_m(self) -> FloatArray | None:
        """Mean of the target points (3,), or None when the target was not seen."""
        if len(self.target_points_m) == 0:
            return None
        return self.target_points_m.mean(axis=0, dtype=np.float64)


def _as_points(points: NDArray[np.floating] | None, name: str) -> NDArray[np.float32]:
    if points is None:
        return np.zeros((0, 3), dtype=np.float32)
    arr = np.asarray(points, dtype=np.float32)
    if arr.size == 0:
        return arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must be a (P, 3) array of points, got shape {arr.shape}")
    return arr


def scene_from_depth(
    depth_m: NDArray[np.floating],
    intrinsics: FloatArray,
    camera_to_base: FloatArray,
    target_mask: NDArray[np.bool_] | None,
    avoid_masks: Mapping[str, NDArray[np.bool_]] | None = None,
    eef_position_m: FloatArray | None = None,
    scene_mask: NDArray[np.bool_] | None = None,
    scene_stride: int = 2,
    object_stride: int = 1,
    min_depth_m: float = 0.05,
    max_depth_m: float = 3.0,
) -> SceneGeometry:
    """Build the SceneGeometry of one depth frame with the perception masks.

    The scene cloud is subsampled with `scene_stride` (obstacles only need voxel-level density); target and
    avoid objects keep `object_stride` (usually every pixel) because their centroid and extent matter.

    Args:
        depth_m, intrinsics, camera_to_base: as for `backproject_depth`.
        target_mask: (H, W) bool mask of the stage's target; None or all False when not seen.
        avoid_masks: avoid phrase -> (H, W) bool mask.
        eef_position_m: (3,) tool-centre point, or None.
        scene_mask: optional (H, W) bool of the pixels that may be obstacles; pass False on the robot's own
            pixels (from a simulator's segmentation) so the arm does not repel itself.
        scene_stride: pixel stride for the scene cloud.
        object_stride: pixel stride for the target and avoid clouds.
        min_depth_m, max_depth_m: valid depth range.
    """
    common = {"min_depth_m": min_depth_m, "max_depth_m": max_depth_m}
    scene = backproject_depth(
        depth_m, intrinsics, camera_to_base, mask=scene_mask, stride=scene_stride, **common
    )
    target: NDArray[np.float32]
    if target_mask is None:
        target = np.zeros((0, 3), dtype=np.float32)
    else:
        target = backproject_depth(
            depth_m, intrinsics, camera_to_base, mask=target_mask, stride=object_stride, **common
        )
    avoid = {
        phrase: backproject_depth(depth_m, intrinsics, camera_to_base, mask=m, stride=object_stride, **common)
        for phrase, m in (avoid_masks or {}).items()
    }
    return SceneGeometry(scene, target, eef_position_m, avoid)
