"""AFI numerics on hand-checked cases: trap detection, rollback, waypoints, scoring, batched FK."""

from __future__ import annotations

import numpy as np
import pytest

from afi_bt.afi.rollback import select_rollback_point
from afi_bt.afi.scorer import score_candidates
from afi_bt.afi.trap import detect_memory_trap
from afi_bt.afi.waypoints import sample_waypoints
from afi_bt.kinematics.piper_description import (
    PIPER_HOME_RAD,
    PIPER_JOINT_LIMITS_RAD,
    dh_tcp_position,
)
from afi_bt.kinematics.piper_kinematics import PiperKinematics
from afi_bt.saf.field import AffordanceField
from afi_bt.saf.grid import VoxelGrid

TARGET = np.array([0.4, 0.0, 0.05])


def history(stationary_from_s: float, rest_m: np.ndarray, duration_s: float = 2.0, rate_hz: float = 10.0):
    """Times and positions: moving along x at 0.2 m/s until `stationary_from_s`, then still at `rest_m`."""
    times = np.arange(0.0, duration_s + 1e-9, 1.0 / rate_hz)
    moving = np.clip(stationary_from_s - times, 0.0, None) * 0.2
    positions = rest_m - np.outer(moving, [1.0, 0.0, 0.0])
    return times, positions


def test_trap_needs_both_stuck_and_far() -> None:
    far, near = np.array([0.1, 0.2, 0.2]), TARGET + [0.0, 0.0, 0.03]
    times, positions = history(0.5, far)
    check = detect_memory_trap(times, positions, TARGET, window_s=1.0, eps_stuck_m=0.01, eps_far_m=0.1)
    assert check.trapped and check.window_filled
    assert check.displacement_m == pytest.approx(0.0) and check.distance_m == pytest.approx(
        np.linalg.norm(far - TARGET)
    )
    assert "trap" in check.reason
    # Stuck but near the goal (grasping): no trap.
    times, positions = history(0.5, near)
    check = detect_memory_trap(times, positions, TARGET, 1.0, 0.01, 0.1)
    assert not check.trapped and "near the goal" in check.reason
    # Far but still moving: no trap.
    times, positions = history(2.0, far)
    check = detect_memory_trap(times, positions, TARGET, 1.0, 0.01, 0.1)
    assert not check.trapped and check.displacement_m == pytest.approx(0.2) and "moving" in check.reason


def test_trap_window_compares_with_the_sample_one_window_back() -> None:
    times, positions = history(0.5, np.array([0.1, 0.2, 0.2]))
    # At t = 1.2 s the sample 1 s back (t = 0.2 s) was still moving: 0.3 s * 0.2 m/s = 0.06 m.
    check = detect_memory_trap(times[:13], positions[:13], TARGET, 1.0, 0.01, 0.1)
    assert not check.trapped and check.displacement_m == pytest.approx(0.06)
    # At t = 1.5 s the sample 1 s back is t = 0.5 s, the first still one.
    check = detect_memory_trap(times[:16], positions[:16], TARGET, 1.0, 0.01, 0.1)
    assert check.trapped and check.displacement_m == pytest.approx(0.0, abs=1e-12)


def test_no_trap_before_the_window_is_filled_or_without_a_target() -> None:
    times, positions = history(0.0, np.array([0.1, 0.2, 0.2]))
    short = detect_memory_trap(times[:5], positions[:5], TARGET, 1.0, 0.01, 0.1)
    assert not short.trapped and not short.window_filled and np.isnan(short.displacement_m)
    assert "0.40 s of the 1.00 s window" in short.reason
    blind = detect_memory_trap(times, positions, None, 1.0, 0.01, 0.1)
    assert not blind.trapped and blind.window_filled and np.isnan(blind.distance_m)
    empty = detect_memory_trap(np.zeros(0), np.zeros((0, 3)), TARGET, 1.0, 0.01, 0.1)
    assert not empty.trapped and not empty.window_filled
    with pytest.raises(ValueError, match="non-decreasing"):
        detect_memory_trap(times[::-1], positions, TARGET, 1.0, 0.01, 0.1)
    with pytest.raises(ValueError, match="window_s"):
        detect_memory_trap(times, positions, TARGET, 0.0, 0.01, 0.1)


def test_joint_stillness_criterion_tells_wrist_work_from_a_trap() -> None:
    far = np.array([0.1, 0.2, 0.2])
    times, positions = history(0.5, far)
    # The TCP is still from t = 0.5 s; the wrist (joint 6) turns 0.5 rad/s all along.
    joints = np.zeros((len(times), 6))
    joints[:, 5] = 0.5 * times
    working = detect_memory_trap(times, positions, TARGET, 1.0, 0.01, 0.1, joints, eps_joint_rad=0.1)
    assert not working.trapped and working.joint_motion_rad == pytest.approx(0.5)
    assert "working in place" in working.reason
    still = detect_memory_trap(times, positions, TARGET, 1.0, 0.01, 0.1, np.zeros_like(joints), 0.1)
    assert still.trapped and still.joint_motion_rad == pytest.approx(0.0)
    # Without eps_joint_rad the paper's position-only criterion holds (and still reports the joint motion).
    paper = detect_memory_trap(times, positions, TARGET, 1.0, 0.01, 0.1, joints)
    assert paper.trapped and paper.joint_motion_rad == pytest.approx(0.5)
    with pytest.raises(ValueError, match="joints_rad"):
        detect_memory_trap(times, positions, TARGET, 1.0, 0.01, 0.1, None, eps_joint_rad=0.1)


def x_ramp_field() -> AffordanceField:
    """Voxel centres at 0, 0.1, .. 1.0 m on each axis; the cost is x (exactly, for x in [0, 1])."""
    grid = VoxelGrid(np.full(3, -0.05), np.full(3, 1.05), 11)
    cost = np.broadcast_to(np.linspace(0.0, 1.0, 11)[:, None, None], grid.shape)
    return AffordanceField(grid, cost)


def test_rollback_picks_the_lowest_cost_and_the_latest_of_ties() -> None:
    field = x_ramp_field()
    hist = np.array([[0.8, 0.5, 0.5], [0.3, 0.5, 0.5], [0.6, 0.5, 0.5], [1.5, 0.5, 0.5], [0.5, 0.5, 0.5]])
    choice = select_rollback_point(hist, field)
    assert choice.index == 1
    np.testing.assert_allclose(choice.position_m, [0.3, 0.5, 0.5])
    assert choice.cost == pytest.approx(0.3)
    tied = np.array([[0.3, 0.1, 0.5], [0.7, 0.5, 0.5], [0.3, 0.9, 0.5], [0.9, 0.5, 0.5]])
    assert select_rollback_point(tied, field).index == 2
    with pytest.raises(ValueError, match="non-empty"):
        select_rollback_point(np.zeros((0, 3)), field)


def test_waypoints_are_low_cost_inside_the_ball_and_apart() -> None:
    field = x_ramp_field()
    centre = np.array([0.5, 0.5, 0.5])
    ways = sample_waypoints(field, centre, 0.1, 8, np.random.default_rng(0), min_separation_m=0.03)
    assert len(ways) == 8 and ways.positions_m.shape == (8, 3)
    assert np.all(np.linalg.norm(ways.positions_m - centre, axis=1) <= 0.1 + 1e-12)
    gaps = np.linalg.norm(ways.positions_m[:, None] - ways.positions_m[None], axis=-1)
    assert gaps[~np.eye(8, dtype=bool)].min() >= 0.03
    assert np.all(np.diff(ways.costs) >= 0)
    np.testing.assert_allclose(ways.costs, field.query(ways.positions_m))
    # The best lies at the low-x side of the ball, where a human would look (cost = x).
    assert ways.positions_m[0, 0] < 0.5 - 0.08
    assert np.all(ways.positions_m[:, 0] < 0.5)
    again = sample_waypoints(field, centre, 0.1, 8, np.random.default_rng(0), min_separation_m=0.03)
    np.testing.assert_array_equal(again.positions_m, ways.positions_m)
    other = sample_waypoints(field, centre, 0.1, 8, np.random.default_rng(1), min_separation_m=0.03)
    assert not np.array_equal(other.positions_m, ways.positions_m)


def test_waypoint_separation_and_height_limits() -> None:
    field = x_ramp_field()
    centre = np.array([0.5, 0.5, 0.5])
    clustered = sample_waypoints(field, centre, 0.1, 8, np.random.default_rng(0), min_separation_m=0.0)
    spread = sample_waypoints(field, centre, 0.1, 8, np.random.default_rng(0), min_separation_m=0.03)
    assert np.ptp(clustered.positions_m, axis=0).max() < np.ptp(spread.positions_m, axis=0).max()
    high = sample_waypoints(field, centre, 0.1, 5, np.random.default_rng(0), z_min_m=0.55)
    assert np.all(high.positions_m[:, 2] >= 0.55)
    # A 1 cm ball cannot hold points 5 cm apart: one waypoint comes back.
    assert len(sample_waypoints(field, centre, 0.01, 5, np.random.default_rng(0), min_separation_m=0.05)) == 1
    # A ball entirely outside the grid: none.
    assert len(sample_waypoints(field, np.array([3.0, 3.0, 3.0]), 0.1, 5, np.random.default_rng(0))) == 0


WIDE_LIMITS = np.tile([-10.0, 10.0], (6, 1))


def positions_from_first_three_joints(q: np.ndarray) -> np.ndarray:
    """A stand-in FK that makes trajectories easy to reason about: joints 1..3 are the position."""
    return np.asarray(q)[..., :3]


def chunk_through(*points: list[float], steps: int = 4) -> np.ndarray:
    """(steps, 7) chunk whose stand-in FK visits `points` (repeating the last)."""
    rows = [list(points[min(i, len(points) - 1)]) + [0.0, 0.0, 0.0, 0.05] for i in range(steps)]
    return np.array(rows)


def test_scorer_picks_the_chunk_that_stays_in_low_cost_space() -> None:
    field = x_ramp_field()
    chunks = np.stack(
        [
            np.stack(
                [
                    chunk_through([0.5, 0.5, 0.5], [0.7, 0.5, 0.5]),
                    chunk_through([0.5, 0.5, 0.5], [0.6, 0.5, 0.5]),
                ]
            ),
            np.stack(
                [
                    chunk_through([0.5, 0.5, 0.5], [0.2, 0.5, 0.5]),
                    chunk_through([0.5, 0.5, 0.5], [0.4, 0.5, 0.5]),
                ]
            ),
        ]
    )
    calls = []

    def fk(q: np.ndarray) -> np.ndarray:
        calls.append(q.shape)
        return positions_from_first_three_joints(q)

    result = score_candidates(chunks, fk, field, WIDE_LIMITS)
    assert calls == [(2 * 2 * 4, 6)]  # one batched call
    assert result.best_index == (1, 0) and not result.rejected
    # Costs by hand: x per step; chunk (1, 0) visits x = 0.5, 0.2, 0.2, 0.2.
    assert result.best_cost == pytest.approx(0.5 + 3 * 0.2)
    assert result.costs.shape == (2, 2) and result.costs[0, 0] > result.costs[0, 1] > result.costs[1, 1]


def test_scorer_rejects_nan_and_out_of_limit_chunks_with_reasons() -> None:
    field = x_ramp_field()
    good = chunk_through([0.5, 0.5, 0.5])
    nan = good.copy()
    nan[2, 2] = np.nan
    wild = good.copy()
    wild[3, 1] = 20.0  # J2 beyond its limit at step 3
    better_but_nan = chunk_through([0.1, 0.5, 0.5])
    better_but_nan[1, 6] = np.inf
    chunks = np.stack([good, nan, wild, better_but_nan])  # (M, H, 7)
    result = score_candidates(chunks, positions_from_first_three_joints, field, WIDE_LIMITS)
    assert result.costs.shape == (4, 1) and result.best_index == (0, 0)
    assert np.isinf(result.costs[1:, 0]).all()
    assert "J3 at step 2" in result.rejected[(1, 0)] and "non-finite" in result.rejected[(1, 0)]
    assert result.rejected[(2, 0)].startswith(
        "J2 at step 3 is 20.000 rad, outside its limits [-10.000, 10.000]"
    )
    assert "the gripper at step 1" in result.rejected[(3, 0)]
    everything_bad = score_candidates(chunks[1:], positions_from_first_three_joints, field, WIDE_LIMITS)
    assert (
        everything_bad.best_index is None
        and everything_bad.all_rejected
        and everything_bad.best_cost == np.inf
    )


def test_scorer_ties_go_to_the_lowest_flat_index() -> None:
    field = x_ramp_field()
    same = chunk_through([0.3, 0.5, 0.5])
    chunks = np.stack([np.stack([chunk_through([0.9, 0.5, 0.5]), same]), np.stack([same, same])])
    assert score_candidates(chunks, positions_from_first_three_joints, field, WIDE_LIMITS).best_index == (
        0,
        1,
    )


def test_scorer_with_the_real_arm_prefers_reaching_towards_the_target() -> None:
    # A field that is the distance to a point in front of the robot; two chunks from home, one turning J1
    # towards +y (away), one lowering the arm towards the point: the lowering one wins.
    grid = VoxelGrid(np.array([-0.2, -0.6, -0.1]), np.array([0.8, 0.6, 0.7]), 40)
    goal = dh_tcp_position(PIPER_HOME_RAD + [0.0, 0.3, -0.2, 0.0, 0.0, 0.0])
    cost = np.linalg.norm(grid.centres() - goal, axis=-1)
    field = AffordanceField(grid, cost / cost.max())
    steps = np.linspace(0.0, 1.0, 10)[:, None]
    towards = PIPER_HOME_RAD + steps * [0.0, 0.3, -0.2, 0.0, 0.0, 0.0]
    away = PIPER_HOME_RAD + steps * [0.8, 0.0, 0.0, 0.0, 0.0, 0.0]
    grip = np.full((10, 1), 0.05)
    chunks = np.stack([np.hstack([away, grip]), np.hstack([towards, grip])])[None]
    result = score_candidates(chunks, PiperKinematics().forward_positions, field, PIPER_JOINT_LIMITS_RAD)
    assert result.best_index == (0, 1)
    beyond = chunks.copy()
    beyond[0, 1, 5, 4] = 1.5  # J5 past +1.22
    rejected = score_candidates(beyond, PiperKinematics().forward_positions, field, PIPER_JOINT_LIMITS_RAD)
    assert rejected.best_index == (0, 0) and "J5 at step 5" in rejected.rejected[(0, 1)]


def test_numerics_import_neither_py_trees_nor_pluggy_nor_plugins() -> None:
    import ast
    import pathlib

    import afi_bt

    root = pathlib.Path(afi_bt.__file__).parent
    for path in [*sorted((root / "saf").glob("*.py")), *sorted((root / "afi").glob("*.py"))]:
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                names.add(node.module)
        forbidden = {
            n for n in names if n.split(".")[0] in ("py_trees", "pluggy") or n.startswith("afi_bt.plugins")
        }
        assert not forbidden, f"{path.name} imports {sorted(forbidden)}"
