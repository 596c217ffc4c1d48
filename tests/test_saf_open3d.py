"""The numpy point-cloud helpers agree with open3d, the reference implementation they follow."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from afi_bt.saf.pointcloud import read_ply, remove_statistical_outliers, voxel_downsample, write_ply

o3d = pytest.importorskip("open3d")


def _cloud(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    dense = rng.normal([0.3, 0.0, 0.05], 0.02, size=(2000, 3))
    strays = rng.uniform(-0.5, 0.5, size=(20, 3))
    return np.vstack([dense, strays])


def _o3d(points: np.ndarray):
    cloud = o3d.geometry.PointCloud()
    cloud.points = o3d.utility.Vector3dVector(points)
    return cloud


def test_voxel_downsample_matches_open3d():
    points = _cloud()
    ours = voxel_downsample(points, 0.01)
    theirs = np.asarray(_o3d(points).voxel_down_sample(0.01).points)
    assert len(ours) == len(theirs)
    distance, _ = cKDTree(theirs).query(ours)
    assert distance.max() < 1e-5  # the same cubes, so the same means


def test_statistical_outlier_removal_matches_open3d():
    points = _cloud(1)
    _, keep = remove_statistical_outliers(points, num_neighbors=20, std_ratio=2.0)
    _, index = _o3d(points).remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)
    theirs = np.zeros(len(points), bool)
    theirs[np.asarray(index)] = True
    assert not keep[-20:].any() and not theirs[-20:].any()  # the strays go in both
    assert np.mean(keep == theirs) > 0.99  # open3d counts the point itself among its neighbours


def test_ply_files_are_readable_by_open3d(tmp_path):
    points = _cloud(2).astype(np.float32)
    path = tmp_path / "cloud.ply"
    write_ply(path, points)
    np.testing.assert_allclose(np.asarray(o3d.io.read_point_cloud(str(path)).points), points, atol=1e-6)
    o3d.io.write_point_cloud(str(tmp_path / "back.ply"), _o3d(points.astype(np.float64)), write_ascii=False)
    np.testing.assert_allclose(read_ply(tmp_path / "back.ply")["points_m"], points, atol=1e-6)
