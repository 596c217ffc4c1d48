"""The built-in subfields: target guidance, obstacle avoidance with its exemptions, avoid regions."""

from __future__ import annotations

import numpy as np
import pytest

from afi_bt.params import ParameterError
from afi_bt.plugins import builtin
from afi_bt.plugins.subfields.avoid_region import AvoidRegion, AvoidRegionConfig
from afi_bt.plugins.subfields.obstacle_avoidance import ObstacleAvoidance, ObstacleAvoidanceConfig
from afi_bt.plugins.subfields.target_guidance import TargetGuidance, TargetGuidanceConfig
from afi_bt.registry import PluginRegistry
from afi_bt.saf.field import build_saf
from afi_bt.saf.grid import VoxelGrid
from afi_bt.saf.scene import SceneGeometry, scene_from_depth
from afi_bt.saf.synthetic import render_tabletop, tabletop_grid

NONE = np.zeros((0, 3))


def grid_1cm() -> VoxelGrid:
    """20^3 voxels of exactly 1 cm: voxel i has its centre at 0.005 + 0.01 i."""
    return VoxelGrid(np.zeros(3), np.full(3, 0.2), 20)


def centre(i: int, j: int, k: int) -> np.ndarray:
    return grid_1cm().voxel_to_world([i, j, k])


def test_target_guidance_is_zero_at_the_centroid_and_grows_with_distance() -> None:
    grid = grid_1cm()
    target = np.array([centre(5, 5, 5) - [0.002, 0, 0], centre(5, 5, 5) + [0.002, 0, 0]])
    cost = TargetGuidance().compute(SceneGeometry(NONE, target), grid)
    assert cost.shape == grid.shape and cost.dtype == np.float32
    assert np.unravel_index(np.argmin(cost), cost.shape) == (5, 5, 5)
    assert cost[5, 5, 5] == pytest.approx(0.0, abs=1e-6)
    assert cost.max() == pytest.approx(1.0)  # at the farthest corner, (19, 19, 19)
    assert cost[19, 19, 19] == pytest.approx(1.0)
    # Linear in distance: 3 voxels away costs 3/4 of 4 voxels away.
    assert cost[8, 5, 5] / cost[9, 5, 5] == pytest.approx(0.75, rel=1e-5)
    saturated = TargetGuidance(TargetGuidanceConfig(saturation_distance_m=0.05)).compute(
        SceneGeometry(NONE, target), grid
    )
    assert saturated[7, 5, 5] == pytest.approx(0.4, abs=1e-5) and saturated[15, 5, 5] == 1.0


def test_target_guidance_without_a_target() -> None:
    grid = grid_1cm()
    assert np.all(TargetGuidance().compute(SceneGeometry(NONE, NONE), grid) == 1.0)
    with pytest.raises(ValueError, match="no target points"):
        TargetGuidance(TargetGuidanceConfig(when_no_target="error")).compute(SceneGeometry(NONE, NONE), grid)


def test_obstacle_cost_is_one_on_the_obstacle_and_ramps_to_zero() -> None:
    grid = grid_1cm()
    obstacle = centre(10, 10, 10)[None, :]
    sub = ObstacleAvoidance(ObstacleAvoidanceConfig(influence_radius_m=0.04))
    cost = sub.compute(SceneGeometry(obstacle, NONE), grid)
    assert cost[10, 10, 10] == 1.0
    assert cost[12, 10, 10] == pytest.approx(0.5, abs=1e-5)  # 2 cm of a 4 cm radius
    assert cost[10, 13, 10] == pytest.approx(0.25, abs=1e-5)
    assert cost[14, 10, 10] == 0.0 and cost[2, 2, 2] == 0.0


def test_obstacle_exemptions_near_the_eef_and_the_target() -> None:
    grid = grid_1cm()
    config = ObstacleAvoidanceConfig(
        influence_radius_m=0.04, eef_exempt_radius_m=0.015, target_buffer_m=0.015
    )
    sub = ObstacleAvoidance(config)
    near_eef, near_target, elsewhere = centre(4, 4, 4), centre(15, 15, 4), centre(4, 15, 15)
    scene_points = np.array([near_eef, near_target, elsewhere])
    # The EEF one voxel from an obstacle; a target point one voxel from another.
    scene = SceneGeometry(scene_points, centre(15, 16, 4)[None, :], eef_position_m=centre(5, 4, 4))
    cost = sub.compute(scene, grid)
    assert cost[4, 15, 15] == 1.0  # an ordinary obstacle
    assert cost[4, 4, 4] == 0.0 and cost[6, 4, 4] == 0.0 and cost[5, 5, 4] == 0.0  # within 1.5 cm of the EEF
    assert cost[3, 4, 4] == pytest.approx(0.75)  # 2 cm from the EEF, 1 cm from the obstacle: not exempt
    assert cost[15, 15, 4] == 0.0 and cost[16, 16, 4] == 0.0  # within 1.5 cm of the target point
    assert cost[15, 14, 4] == pytest.approx(0.75)  # 2 cm from the target: the obstacle ramp again
    no_exemptions = ObstacleAvoidance(ObstacleAvoidanceConfig(0.04, 0.0, 0.0)).compute(scene, grid)
    assert no_exemptions[4, 4, 4] == 1.0 and no_exemptions[15, 15, 4] == 1.0


def test_min_obstacle_height_ignores_the_table() -> None:
    grid = grid_1cm()
    table = np.array([centre(i, 10, 0) for i in range(20)])
    keep = ObstacleAvoidance(ObstacleAvoidanceConfig(influence_radius_m=0.03)).compute(
        SceneGeometry(table, NONE), grid
    )
    drop = ObstacleAvoidance(
        ObstacleAvoidanceConfig(influence_radius_m=0.03, min_obstacle_height_m=0.02)
    ).compute(SceneGeometry(table, NONE), grid)
    assert keep[3, 10, 0] == 1.0 and keep[3, 10, 1] > 0.6
    assert np.all(drop == 0.0)


def test_avoid_region_repels_from_the_named_objects_only() -> None:
    grid = grid_1cm()
    scene = SceneGeometry(
        NONE,
        NONE,
        avoid_points_m={"black cup": centre(5, 5, 5)[None, :], "red cup": centre(15, 15, 15)[None, :]},
    )
    both = AvoidRegion(AvoidRegionConfig(influence_radius_m=0.05)).compute(scene, grid)
    assert both[5, 5, 5] == 1.0 and both[15, 15, 15] == 1.0
    assert both[5, 5, 8] == pytest.approx(0.4, abs=1e-5) and both[10, 10, 10] == 0.0
    black = AvoidRegion(AvoidRegionConfig(influence_radius_m=0.05, phrases=("black cup",))).compute(
        scene, grid
    )
    assert black[5, 5, 5] == 1.0 and black[15, 15, 15] == 0.0
    assert np.all(AvoidRegion().compute(SceneGeometry(NONE, NONE), grid) == 0.0)


def test_configs_reject_bad_values_through_the_registry() -> None:
    registry = PluginRegistry(load_entry_points=False, extra_modules=[("afi-bt", builtin)])
    assert {"target_guidance", "obstacle_avoidance", "avoid_region"} <= set(registry.names("subfield"))
    built = registry.create("subfield", "obstacle_avoidance", {"target_buffer_m": "0.03"})
    assert isinstance(built, ObstacleAvoidance) and built.config.target_buffer_m == 0.03
    with pytest.raises(ParameterError, match="influence_radius_m"):
        registry.create("subfield", "avoid_region", {"influence_radius_m": 0})
    with pytest.raises(ParameterError, match="when_no_target"):
        registry.create("subfield", "target_guidance", {"when_no_target": "zeros"})


@pytest.fixture(scope="module")
def tabletop():  # type: ignore[no-untyped-def]
    frame = render_tabletop(seed=3)
    scene = scene_from_depth(
        frame.depth_m,
        frame.intrinsics,
        frame.camera_to_base,
        frame.masks["carrot"],
        {"black cup": frame.masks["black cup"]},
        eef_position_m=[0.30, 0.0, 0.25],
    )
    return frame, scene


def test_paper_field_on_the_tabletop(tabletop) -> None:  # type: ignore[no-untyped-def]
    frame, scene = tabletop
    grid = tabletop_grid(64)
    field = build_saf(scene, grid, [(1.0, TargetGuidance()), (1.0, ObstacleAvoidance())], 2.0)
    carrot_lo, carrot_hi = frame.boxes["carrot"]
    grasp = np.array([(carrot_lo[0] + carrot_hi[0]) / 2, (carrot_lo[1] + carrot_hi[1]) / 2, 0.04])
    # The minimum is at the carrot, and the grasp pose just above it is cheap although it is near the table.
    assert np.linalg.norm(field.argmin_position_m() - scene.target_centroid_m) < 0.02
    assert field.query(grasp) < 0.1
    # Skimming the table far from the carrot is costly; the same point 15 cm higher is not as costly.
    skim, above = np.array([0.65, 0.28, 0.01]), np.array([0.65, 0.28, 0.16])
    assert field.query(skim) > field.query(above) + 0.2
    # The pot (an obstacle) costs more than free space at the same distance from the carrot.
    pot_rim = np.array([0.38, -0.14, 0.10])
    c = scene.target_centroid_m
    mirror = np.array(
        [c[0] + np.linalg.norm(pot_rim[:2] - c[:2]), c[1], pot_rim[2]]
    )  # free space, same radius
    assert field.query(pot_rim) > field.query(mirror) + 0.1


def test_avoid_region_raises_the_cost_around_the_black_cup(tabletop) -> None:  # type: ignore[no-untyped-def]
    frame, scene = tabletop
    grid = tabletop_grid(64)
    base = [(1.0, TargetGuidance()), (1.0, ObstacleAvoidance())]
    plain = build_saf(scene, grid, base, 2.0)
    avoiding = build_saf(scene, grid, [*base, (1.0, AvoidRegion())], 2.0)
    lo, hi = frame.boxes["black cup"]
    above_cup = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.03])
    assert avoiding.query(above_cup) > plain.query(above_cup) + 0.1
    assert np.linalg.norm(avoiding.argmin_position_m() - scene.target_centroid_m) < 0.02


@pytest.mark.parametrize("name", ["target_guidance", "obstacle_avoidance", "avoid_region"])
def test_builtin_subfields_pass_the_contract_kit(name: str) -> None:
    from afi_bt.testing.contracts import check_subfield

    registry = PluginRegistry(load_entry_points=False, extra_modules=[("afi-bt", builtin)])
    rng = np.random.default_rng(0)
    grid = VoxelGrid(np.zeros(3), np.ones(3), 16)
    full = SceneGeometry(
        rng.random((100, 3)), 0.4 + 0.1 * rng.random((10, 3)), [0.5, 0.5, 0.8], {"cup": rng.random((5, 3))}
    )
    for scene in (full, SceneGeometry(NONE, NONE)):
        check_subfield(registry.create("subfield", name), scene, grid)
