"""Voxel grid, trilinear queries, fusion and the coarse-grid build, on hand-checked cases."""

from __future__ import annotations

import numpy as np
import pytest

from afi_bt.plugins.subfields.obstacle_avoidance import ObstacleAvoidance
from afi_bt.plugins.subfields.target_guidance import TargetGuidance
from afi_bt.saf.field import AffordanceField, build_saf, fuse_subfields, resample
from afi_bt.saf.grid import VoxelGrid
from afi_bt.saf.scene import scene_from_depth
from afi_bt.saf.synthetic import render_tabletop, tabletop_grid


def unit_grid(n: int = 4) -> VoxelGrid:
    # Voxel size 0.1 x 0.2 x 0.05 m (anisotropic on purpose).
    return VoxelGrid(np.zeros(3), np.array([0.1, 0.2, 0.05]) * n, n)


def test_grid_validation() -> None:
    with pytest.raises(ValueError, match="must exceed"):
        VoxelGrid(np.zeros(3), np.array([1.0, 0.0, 1.0]), 10)
    with pytest.raises(ValueError, match="resolution"):
        VoxelGrid(np.zeros(3), np.ones(3), 1)


def test_index_world_round_trip_and_cached_centres() -> None:
    grid = unit_grid()
    np.testing.assert_allclose(grid.voxel_size_m, [0.1, 0.2, 0.05])
    np.testing.assert_allclose(grid.voxel_to_world([0, 0, 0]), [0.05, 0.1, 0.025])
    idx = np.array([[1.0, 2.0, 3.0], [0.25, 1.5, 2.75]])
    np.testing.assert_allclose(grid.world_to_voxel(grid.voxel_to_world(idx)), idx)
    centres = grid.centres()
    assert centres.shape == (4, 4, 4, 3) and centres is grid.centres()
    np.testing.assert_allclose(centres[3, 1, 2], grid.voxel_to_world([3, 1, 2]), atol=1e-7)


def test_occupancy_marks_the_right_voxels() -> None:
    grid = unit_grid()
    points = np.array(
        [
            [0.05, 0.1, 0.025],  # voxel (0, 0, 0)
            [0.39, 0.79, 0.199],  # voxel (3, 3, 3)
            [0.4, 0.8, 0.2],  # the upper corner belongs to the last voxel
            [0.41, 0.1, 0.1],  # outside
            [np.nan, 0.1, 0.1],  # invalid
            [0.15, 0.45, 0.11],  # voxel (1, 2, 2)
        ],
        dtype=np.float32,
    )
    occ = grid.occupancy(points)
    assert set(map(tuple, np.argwhere(occ))) == {(0, 0, 0), (3, 3, 3), (1, 2, 2)}


def test_trilinear_query_exact_at_centres_linear_between_and_one_outside() -> None:
    grid = unit_grid()
    rng = np.random.default_rng(0)
    cost = rng.random(grid.shape).astype(np.float32)
    field = AffordanceField(grid, cost)
    # Exact at every voxel centre.
    np.testing.assert_allclose(field.query(grid.centres()), cost, atol=1e-6)
    # Halfway between two centres along y: their mean.
    a, b = grid.voxel_to_world([1, 1, 2]), grid.voxel_to_world([1, 2, 2])
    np.testing.assert_allclose(field.query((a + b) / 2), (cost[1, 1, 2] + cost[1, 2, 2]) / 2, atol=1e-6)
    # A quarter of the way along x, y and z: the trilinear weights by hand.
    p = grid.voxel_to_world([0.25, 0.25, 0.25])
    w = np.array([0.75, 0.25])
    by_hand = np.einsum("i,j,k,ijk->", w, w, w, cost[:2, :2, :2])
    np.testing.assert_allclose(field.query(p), by_hand, atol=1e-6)
    # Outside the box or NaN: 1.0, the maximum cost; shapes follow the input.
    out = field.query(np.array([[[-0.01, 0.1, 0.1], [0.1, 0.81, 0.1]], [[np.nan, 0, 0], [0.05, 0.1, 0.025]]]))
    assert out.shape == (2, 2)
    np.testing.assert_allclose(out[0], [1.0, 1.0])
    assert out[1, 0] == 1.0 and out[1, 1] == pytest.approx(cost[0, 0, 0], abs=1e-6)
    # Between the outermost centre and the face, the nearest centre's value holds.
    assert field.query(np.array([0.001, 0.1, 0.025])) == pytest.approx(cost[0, 0, 0], abs=1e-6)


def test_trilinear_reproduces_a_linear_field_everywhere_inside() -> None:
    grid = unit_grid(6)
    c = grid.centres().astype(np.float64)
    linear = 0.1 + 0.5 * c[..., 0] + 0.2 * c[..., 1] - 0.3 * c[..., 2]
    field = AffordanceField(grid, linear)
    lo, hi = grid.voxel_to_world([0, 0, 0]), grid.voxel_to_world([5, 5, 5])
    points = np.random.default_rng(1).uniform(lo, hi, size=(500, 3))
    expected = 0.1 + 0.5 * points[:, 0] + 0.2 * points[:, 1] - 0.3 * points[:, 2]
    np.testing.assert_allclose(field.query(points), expected, atol=1e-6)


def test_fuse_is_the_normalised_weighted_sum() -> None:
    grid = unit_grid()
    rng = np.random.default_rng(2)
    a, b = rng.random(grid.shape), rng.random(grid.shape)
    field = fuse_subfields(grid, [(2.0, a), (0.5, b)], smoothing_sigma_vox=0.0)
    raw = 2.0 * a + 0.5 * b
    np.testing.assert_allclose(field.cost_vox, (raw - raw.min()) / (raw.max() - raw.min()), atol=1e-6)
    smooth = fuse_subfields(grid, [(1.0, a)], smoothing_sigma_vox=1.0)
    assert smooth.cost_vox.min() == 0.0 and smooth.cost_vox.max() == pytest.approx(1.0)
    # Smoothing lowers the spread of neighbouring differences.
    assert np.abs(np.diff(smooth.cost_vox, axis=0)).mean() < np.abs(np.diff(field.cost_vox, axis=0)).mean()
    assert np.all(fuse_subfields(grid, [(1.0, np.ones(grid.shape))], 1.0).cost_vox == 0.0)
    with pytest.raises(ValueError, match="at least one"):
        fuse_subfields(grid, [], 1.0)
    with pytest.raises(ValueError, match="shape"):
        fuse_subfields(grid, [(1.0, np.ones((3, 3, 3)))], 1.0)


def test_resample_reproduces_linear_fields_and_clamps_at_the_border() -> None:
    fine = VoxelGrid(np.zeros(3), np.ones(3), 20)
    coarse = fine.coarsened(2)
    assert coarse.resolution == 10
    c = coarse.centres().astype(np.float64)
    values = c[..., 0] + 2 * c[..., 1] + 3 * c[..., 2]
    up = resample(values, coarse, fine)
    assert up.shape == (20, 20, 20)
    f = fine.centres().astype(np.float64)
    interior = (slice(1, -1),) * 3
    np.testing.assert_allclose(up[interior], (f[..., 0] + 2 * f[..., 1] + 3 * f[..., 2])[interior], atol=1e-5)
    # The outermost fine centres lie beyond the outermost coarse ones: along x the edge value holds there.
    edge_x = coarse.axis_centres()[0][0]
    np.testing.assert_allclose(up[0, 5, 5], edge_x + 2 * f[0, 5, 5, 1] + 3 * f[0, 5, 5, 2], atol=1e-5)
    assert up[0, 5, 5] == pytest.approx(up[1, 5, 5] - (f[1, 5, 5, 0] - edge_x), abs=1e-5)


@pytest.fixture(scope="module")
def tabletop_scene():  # type: ignore[no-untyped-def]
    frame = render_tabletop(seed=2)
    return frame, scene_from_depth(
        frame.depth_m,
        frame.intrinsics,
        frame.camera_to_base,
        frame.masks["carrot"],
        eef_position_m=[0.3, 0.0, 0.25],
    )


def test_coarse_build_matches_the_direct_build(tabletop_scene) -> None:  # type: ignore[no-untyped-def]
    frame, scene = tabletop_scene
    grid = tabletop_grid(64)
    subfields = [(1.0, TargetGuidance()), (1.0, ObstacleAvoidance())]
    fast = build_saf(scene, grid, subfields, smoothing_sigma_vox=2.0)
    direct = build_saf(scene, grid, subfields, smoothing_sigma_vox=2.0, coarse_factor=1)
    assert fast.cost_vox.shape == (64, 64, 64)
    assert fast.cost_vox.min() == 0.0 and fast.cost_vox.max() == pytest.approx(1.0)
    difference = np.abs(fast.cost_vox - direct.cost_vox)
    # Measured: mean 0.006, 99th percentile 0.04; the largest gaps sit on the edges of the exemptions.
    assert difference.mean() < 0.015
    assert np.percentile(difference, 99) < 0.08
    # Both put the minimum at the carrot, within two fine voxels of each other.
    assert np.linalg.norm(fast.argmin_position_m() - direct.argmin_position_m()) < 2 * grid.voxel_size_m.max()
    assert np.linalg.norm(fast.argmin_position_m() - scene.target_centroid_m) < 0.02
