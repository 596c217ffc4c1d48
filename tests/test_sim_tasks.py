"""Task specs and success predicates of the simulated Piper, on hand-made states and in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from afi_bt.robots.sim_piper.model import quat_from_matrix, rot_y
from afi_bt.robots.sim_piper.sim_piper import SimPiper
from afi_bt.robots.sim_piper.tasks import (
    CONDITIONS,
    POSITION_SHIFT_M,
    TASKS,
    SceneState,
    build_scene_spec,
    judge,
)
from afi_bt.types import EpisodeSpec

UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])


def _poses(spec, **moved):
    poses = {}
    for obj in spec.objects:
        pose = np.concatenate([obj.position_m, UPRIGHT])
        poses[obj.name] = moved.get(obj.name, pose)
    return poses


def _at(xyz, quat=UPRIGHT):
    return np.concatenate([np.asarray(xyz, float), quat])


def test_every_task_and_condition_builds_with_its_instruction() -> None:
    for task in TASKS:
        for condition in CONDITIONS:
            spec = build_scene_spec(task, condition, 0)
            assert spec.instruction and spec.pick.name in spec.instruction
            assert spec.goal.name in spec.instruction or task == "remove_lid"
    assert build_scene_spec("remove_lid", "task", 0).roles["avoid"] == "black cup"
    assert (
        build_scene_spec("slot_pen", "color", 0).pick.rgba != build_scene_spec("slot_pen", "id", 0).pick.rgba
    )
    assert (
        build_scene_spec("slot_pen", "task", 0).pick.dims["radius"]
        < build_scene_spec("slot_pen", "id", 0).pick.dims["radius"]
    )
    assert build_scene_spec("place_carrot", "background", 0).table_rgba[0] < 0.2


def test_specs_are_reproducible_and_seeds_jitter_them() -> None:
    a = build_scene_spec("stack_tape", "id", 5)
    assert a == build_scene_spec("stack_tape", "id", 5)
    b = build_scene_spec("stack_tape", "id", 6)
    offsets = [
        np.hypot(*np.subtract(x.position_m[:2], y.position_m[:2]))
        for x, y in zip(a.objects, b.objects, strict=True)
    ]
    assert 0.0 < max(offsets) < 0.03
    nominal = build_scene_spec("stack_tape", "id", 5, jitter_m=0.0, yaw_jitter_rad=0.0)
    assert (
        nominal.objects == build_scene_spec("stack_tape", "id", 6, jitter_m=0.0, yaw_jitter_rad=0.0).objects
    )


def test_position_shifts_match_the_appendix() -> None:
    def moved(task: str, name: str) -> float:
        a = build_scene_spec(task, "id", 0, jitter_m=0.0).object(name).position_m
        b = build_scene_spec(task, "position", 0, jitter_m=0.0).object(name).position_m
        return float(np.hypot(a[0] - b[0], a[1] - b[1]))

    assert moved("place_carrot", "carrot") == pytest.approx(0.15, abs=0.01)
    assert moved("remove_lid", "pot") == pytest.approx(0.05, abs=0.005)
    assert moved("slot_pen", "plate") == pytest.approx(0.05, abs=0.005)
    assert moved("stack_tape", "brown tape") == pytest.approx(0.05, abs=0.005)
    assert moved("stack_tape", "grey tape") == pytest.approx(0.05, abs=0.005)


@pytest.mark.parametrize("task", TASKS)
def test_a_layout_shift_moves_what_the_position_condition_moves(task: str) -> None:
    shift = np.array([0.02, -0.07])
    nominal = build_scene_spec(task, "id", 3, jitter_m=0.0)
    moved = build_scene_spec(task, "id", 3, jitter_m=0.0, layout_shift_m=tuple(shift))
    # The position condition has its own seed stream: compare without jitter.
    position = build_scene_spec(task, "position", 3, jitter_m=0.0)
    for a, b, c in zip(nominal.objects, moved.objects, position.objects, strict=True):
        by_shift = np.subtract(b.position_m, a.position_m)[:2]
        by_condition = np.subtract(c.position_m, a.position_m)[:2]
        if np.allclose(by_condition, 0.0):
            np.testing.assert_allclose(by_shift, 0.0, atol=1e-12)  # what stays, stays
        else:
            # (the lid keeps a 2 mm jitter of its own on the pot)
            np.testing.assert_allclose(by_condition, POSITION_SHIFT_M[task], atol=0.003)
            np.testing.assert_allclose(by_shift, shift, atol=1e-12)
    assert moved.pick.position_m != nominal.pick.position_m


def test_carrot_in_the_pot_counts_and_beside_it_does_not() -> None:
    spec = build_scene_spec("place_carrot", "id", 0)
    pot = np.array(spec.goal.position_m)
    inside = _poses(spec, carrot=_at(pot + [0.01, 0.0, 0.02]))
    assert judge(spec, SceneState(inside)).success
    beside = _poses(spec, carrot=_at(pot + [0.10, 0.0, 0.012]))
    assert not judge(spec, SceneState(beside)).success
    on_rim = _poses(spec, carrot=_at(pot + [0.0, 0.0, 0.09]))
    assert not judge(spec, SceneState(on_rim)).success
    held = judge(spec, SceneState(inside, touching_gripper=frozenset({"carrot"})))
    assert not held.success and "gripper" in held.reason


def test_lid_on_the_platter_counts_and_over_its_edge_does_not() -> None:
    spec = build_scene_spec("remove_lid", "id", 0)
    platter = np.array(spec.goal.position_m)
    z = platter[2] + spec.goal.dims["height"] + spec.pick.dims["thickness"] / 2
    on = _poses(spec, lid=_at([platter[0], platter[1] + 0.09, z]))
    assert judge(spec, SceneState(on)).success
    over_edge = _poses(spec, lid=_at([platter[0], platter[1] + 0.16, z]))
    assert not judge(spec, SceneState(over_edge)).success
    still_on_pot = _poses(spec)
    assert not judge(spec, SceneState(still_on_pot)).success


def test_lid_next_to_the_black_cup_counts_only_if_the_cup_stands() -> None:
    spec = build_scene_spec("remove_lid", "task", 0)
    platter = np.array(spec.goal.position_m)
    z = platter[2] + spec.goal.dims["height"] + spec.pick.dims["thickness"] / 2
    lid = _at([platter[0] + spec.goal_offset_m[0], platter[1] + spec.goal_offset_m[1], z])
    assert judge(spec, SceneState(_poses(spec, lid=lid))).success
    cup = spec.object("black cup")
    fallen = _at(cup.position_m, quat_from_matrix(rot_y(math.pi / 2)))
    assert not judge(spec, SceneState(_poses(spec, lid=lid, **{"black cup": fallen}))).success


def test_pen_upright_in_the_holder_counts_and_lying_beside_it_does_not() -> None:
    spec = build_scene_spec("slot_pen", "id", 0)
    holder = np.array(spec.goal.position_m)
    hl = spec.pick.dims["half_length"]
    vertical = quat_from_matrix(rot_y(-math.pi / 2))  # the pen's long (x) axis pointing up
    inserted = _poses(spec, pen=_at(holder + [0.0, 0.0, spec.goal.dims["bottom"] + hl + 0.002], vertical))
    assert judge(spec, SceneState(inserted)).success
    lying = _poses(spec, pen=_at(holder + [0.08, 0.0, 0.007]))
    assert not judge(spec, SceneState(lying)).success
    hovering = _poses(spec, pen=_at(holder + [0.0, 0.0, spec.goal.dims["height"] + hl + 0.01], vertical))
    assert not judge(spec, SceneState(hovering)).success


def test_brown_tape_on_the_grey_tape_counts_unless_off_or_moving() -> None:
    spec = build_scene_spec("stack_tape", "id", 0)
    grey = np.array(spec.goal.position_m)
    h = spec.goal.dims["height"]
    grey_pose = _at([grey[0], grey[1], h / 2])
    stacked = _poses(spec, **{"brown tape": _at([grey[0], grey[1], 1.5 * h]), "grey tape": grey_pose})
    assert judge(spec, SceneState(stacked)).success
    assert not judge(spec, SceneState(stacked, speeds_m_s={"brown tape": 0.2})).success
    off = _poses(spec, **{"brown tape": _at([grey[0] + 0.05, grey[1], 1.5 * h]), "grey tape": grey_pose})
    assert not judge(spec, SceneState(off)).success


def test_simulator_judges_a_carrot_dropped_into_the_pot() -> None:
    driver = SimPiper()
    try:
        driver.reset(EpisodeSpec("place_carrot", "id", 0))
        assert not driver.outcome().success
        pot = np.array(driver.scene_spec.goal.position_m)
        driver.set_object_pose("carrot", pot + [0.0, 0.0, 0.05])
        for _ in range(5):
            driver.wait_for_next_tick()
        verdict = driver.outcome()
        assert verdict.success, verdict.reason
        # On the table beside the pot (and settled there): no.
        driver.set_object_pose("carrot", pot + [0.0, 0.12, 0.02])
        for _ in range(5):
            driver.wait_for_next_tick()
        assert not driver.outcome().success
    finally:
        driver.disconnect()


def test_settling_check_rejects_a_carrot_flying_out_of_the_pot() -> None:
    driver = SimPiper()
    try:
        driver.reset(EpisodeSpec("place_carrot", "id", 0))
        pot = np.array(driver.scene_spec.goal.position_m)
        driver.set_object_pose("carrot", pot + [0.0, 0.0, 0.04])
        # Inside the pot right now, but thrown up and sideways: it will not stay there.
        dof = driver._scene.object_dofs["carrot"]  # noqa: SLF001 (a test reaching into the simulator)
        driver.data.qvel[dof : dof + 3] = [0.0, 1.0, 2.5]
        verdict = driver.outcome()
        assert not verdict.success and "not stable" in verdict.reason
    finally:
        driver.disconnect()
