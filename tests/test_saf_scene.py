"""Back-projection and scene geometry: points land where the pinhole model says they must."""

from __future__ import annotations

import numpy as np
import pytest

from afi_bt.saf.pointcloud import read_ply, remove_statistical_outliers, voxel_downsample, write_ply
from afi_bt.saf.scene import SceneGeometry, backproject_depth, scene_from_depth
from afi_bt.saf.synthetic import look_at_pose, render_tabletop

K = np.array([[2.0, 0.0, 1.5], [0.0, 4.0, 1.0], [0.0, 0.0, 1.0]])


def test_plane_at_known_depth_in_camera_frame() -> None:
    depth = np.full((3, 4), 2.0, dtype=np.float32)
    points = backproject_depth(depth, K, np.eye(4))
    assert points.shape == (12, 3) and points.dtype == np.float32
    # Row-major pixel order: pixel (u=3, v=2) is the last one. x = (3 - 1.5) * 2 / 2, y = (2 - 1) * 2 / 4.
    np.testing.assert_allclose(points[-1], [1.5, 0.5, 2.0])
    # Pixel (u=0, v=0): x = -1.5, y = -0.5.
    np.testing.assert_allclose(points[0], [-1.5, -0.5, 2.0])
    np.testing.assert_allclose(points[:, 2], 2.0)


def test_camera_looking_down_puts_the_table_plane_at_z_zero() -> None:
    pose = look_at_pose(np.array([0.3, 0.0, 1.0]), np.array([0.3, 0.0, 0.0]))
    depth = np.full((4, 4), 1.0, dtype=np.float32)
    points = backproject_depth(depth, np.array([[4.0, 0, 1.5], [0, 4.0, 1.5], [0, 0, 1]]), pose)
    np.testing.assert_allclose(points[:, 2], 0.0, atol=1e-6)
    # The optical axis hits (0.3, 0, 0); the pixel grid is centred on it.
    np.testing.assert_allclose(points[:, :2].mean(axis=0), [0.3, 0.0], atol=1e-6)


def test_invalid_depths_and_masked_pixels_are_dropped() -> None:
    depth = np.array([[1.0, 0.0, np.nan, np.inf], [5.0, 0.01, 1.0, 1.0]], dtype=np.float32)
    points = backproject_depth(depth, K, np.eye(4))
    assert len(points) == 3  # (0,0), (1,2), (1,3)
    mask = np.zeros(depth.shape, dtype=bool)
    mask[1, 2] = True
    only = backproject_depth(depth, K, np.eye(4), mask=mask)
    np.testing.assert_allclose(only, [[(2 - 1.5) / 2.0, 0.0, 1.0]])
    assert len(backproject_depth(depth, K, np.eye(4), max_depth_m=10.0)) == 4


def test_stride_keeps_every_nth_pixel() -> None:
    depth = np.full((5, 7), 1.0, dtype=np.float32)
    points = backproject_depth(depth, K, np.eye(4), stride=2)
    assert len(points) == 3 * 4
    u = points[:, 0] * K[0, 0] + K[0, 2]
    np.testing.assert_allclose(np.unique(np.round(u)), [0, 2, 4, 6])


def test_bad_inputs_raise_with_the_shape() -> None:
    with pytest.raises(ValueError, match="mask shape"):
        backproject_depth(np.ones((3, 4)), K, np.eye(4), mask=np.ones((4, 3), bool))
    with pytest.raises(ValueError, match="stride"):
        backproject_depth(np.ones((3, 4)), K, np.eye(4), stride=0)
    with pytest.raises(ValueError, match=r"\(P, 3\)"):
        SceneGeometry(np.zeros((4, 2)), np.zeros((0, 3)))


def test_scene_geometry_centroid() -> None:
    scene = SceneGeometry(np.zeros((0, 3)), np.array([[0.0, 0.0, 0.0], [0.2, 0.4, 0.0]]), [0.1, 0.2, 0.3])
    np.testing.assert_allclose(scene.target_centroid_m, [0.1, 0.2, 0.0], atol=1e-7)
    assert SceneGeometry(np.zeros((0, 3)), np.zeros((0, 3))).target_centroid_m is None


@pytest.fixture(scope="module")
def frame():  # type: ignore[no-untyped-def]
    return render_tabletop(seed=1)


def test_synthetic_frame_back_projects_onto_the_objects(frame) -> None:  # type: ignore[no-untyped-def]
    scene = scene_from_depth(frame.depth_m, frame.intrinsics, frame.camera_to_base, frame.masks["carrot"])
    lo, hi = frame.boxes["carrot"]
    assert len(scene.target_points_m) > 500
    # Every carrot pixel lands on the carrot box (1 mm depth noise, a few mm of slack).
    assert np.all(scene.target_points_m >= lo - 0.01) and np.all(scene.target_points_m <= hi + 0.01)
    table = scene.scene_points_m[np.abs(scene.scene_points_m[:, 2]) < 0.01]
    assert len(table) > 0.3 * len(scene.scene_points_m)
    cup = scene_from_depth(
        frame.depth_m, frame.intrinsics, frame.camera_to_base, None, {"black cup": frame.masks["black cup"]}
    )
    assert cup.target_centroid_m is None
    cup_lo, cup_hi = frame.boxes["black cup"]
    assert np.all(cup.avoid_points_m["black cup"] >= cup_lo - 0.01)
    assert np.all(cup.avoid_points_m["black cup"] <= cup_hi + 0.01)


def test_voxel_downsample_averages_per_cube() -> None:
    points = np.array([[0.0, 0.0, 0.0], [0.04, 0.0, 0.0], [0.5, 0.5, 0.5]])
    out = voxel_downsample(points, 0.1)
    np.testing.assert_allclose(out, [[0.02, 0.0, 0.0], [0.5, 0.5, 0.5]], atol=1e-7)


def test_statistical_outlier_removal_drops_a_flying_pixel() -> None:
    rng = np.random.default_rng(0)
    cloud = np.vstack([rng.normal(0.0, 0.01, size=(200, 3)), [[0.5, 0.5, 0.5]]])
    kept, mask = remove_statistical_outliers(cloud, num_neighbors=10, std_ratio=2.0)
    assert not mask[-1] and mask[:-1].mean() > 0.9
    assert len(kept) == mask.sum()


def test_ply_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    points = np.array([[0.1, 0.2, 0.3], [-1.0, 2.0, 0.5]], dtype=np.float32)
    colors = np.array([[255, 0, 0], [0, 10, 20]], dtype=np.uint8)
    write_ply(tmp_path / "a.ply", points, colors)
    back = read_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(back["points_m"], points)
    np.testing.assert_array_equal(back["colors"], colors)
    (tmp_path / "b.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n1 2 3\n4 5 6\n"
    )
    np.testing.assert_array_equal(read_ply(tmp_path / "b.ply")["points_m"], [[1, 2, 3], [4, 5, 6]])
