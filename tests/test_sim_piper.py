"""The simulated Piper driver: FK agreement, observations, cameras, determinism, the expert end to end."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from afi_bt.interfaces import RobotDriver, VLABackbone
from afi_bt.kinematics.piper_description import PIPER_JOINT_LIMITS_RAD, dh_tcp_position
from afi_bt.robots.sim_piper.bench import evaluate_expert, run_expert_episode
from afi_bt.robots.sim_piper.config_sim_piper import SimPiperConfig
from afi_bt.robots.sim_piper.expert import SimExpert, tcp_pose
from afi_bt.robots.sim_piper.model import matrix_from_quat
from afi_bt.robots.sim_piper.sim_piper import SimPiper
from afi_bt.robots.sim_piper.tasks import CONDITIONS, TASKS
from afi_bt.types import EpisodeSpec


@pytest.fixture(scope="module")
def driver() -> SimPiper:
    d = SimPiper()
    yield d
    d.disconnect()


def test_driver_and_expert_satisfy_the_interfaces(driver: SimPiper) -> None:
    assert isinstance(driver, RobotDriver)
    assert isinstance(SimExpert(), VLABackbone)
    assert driver.joint_limits_rad.shape == (6, 2)
    assert 0 < driver.max_joint_step_rad <= 1.0


def test_mujoco_tcp_site_matches_the_dh_table(driver: SimPiper) -> None:
    driver.reset(EpisodeSpec("place_carrot", "id", 0))
    model, data = driver.model, driver.data
    scratch = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    arm = [
        model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")]
        for i in range(1, 7)
    ]
    rng = np.random.default_rng(3)
    for q in rng.uniform(PIPER_JOINT_LIMITS_RAD[:, 0], PIPER_JOINT_LIMITS_RAD[:, 1], size=(20, 6)):
        scratch.qpos[:] = data.qpos
        scratch.qpos[arm] = q
        mujoco.mj_kinematics(model, scratch)
        assert np.linalg.norm(scratch.site_xpos[site] - dh_tcp_position(q)) < 1e-4
        assert np.linalg.norm(tcp_pose(q)[:3, 3] - dh_tcp_position(q)) < 1e-9


def test_observation_contents(driver: SimPiper) -> None:
    obs = driver.reset(EpisodeSpec("place_carrot", "id", 0))
    front, wrist = obs.cameras["front"], obs.cameras["wrist"]
    assert front.rgb.shape == (96, 128, 3) and front.rgb.dtype == np.uint8
    assert (
        front.depth_m is not None and front.depth_m.shape == (96, 128) and front.depth_m.dtype == np.float32
    )
    assert front.segmentation is not None and front.segmentation.shape == (96, 128)
    assert {"carrot", "pot", "plate", "table"} <= set(front.segment_labels.values())
    carrot_id = next(i for i, n in front.segment_labels.items() if n == "carrot")
    assert (front.segmentation == carrot_id).sum() > 5
    k = front.intrinsics
    assert k[0, 0] == pytest.approx(48.0 / np.tan(np.radians(58.0) / 2)) and k[0, 2] == pytest.approx(63.5)
    rot = front.camera_to_base[:3, :3]
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) and np.linalg.det(rot) == pytest.approx(1.0)
    # The front camera looks forward-down at the table: its optical axis (z) points down and back at the arm.
    assert rot[2, 2] < -0.3 and rot[0, 2] < 0.0
    assert wrist.rgb.shape == (96, 128, 3) and wrist.depth_m is None
    assert obs.joint_positions_rad.shape == (6,)
    assert obs.gripper_opening_m == pytest.approx(0.07, abs=2e-3)
    assert obs.instruction == "Pick up the carrot and place it in the pot."
    assert set(obs.extras["object_poses"]) == {"plate", "carrot", "pot"}
    assert obs.extras["tick"] == 0 and obs.time_s == 0.0
    assert np.linalg.norm(obs.extras["tcp_position_m"] - dh_tcp_position(obs.joint_positions_rad)) < 1e-6


def test_front_depth_back_projects_onto_the_object(driver: SimPiper) -> None:
    obs = driver.reset(EpisodeSpec("place_carrot", "id", 1))
    frame = obs.cameras["front"]
    carrot_id = next(i for i, n in frame.segment_labels.items() if n == "carrot")
    v, u = np.nonzero(frame.segmentation == carrot_id)
    z = frame.depth_m[v, u].astype(float)
    rays = np.linalg.inv(frame.intrinsics) @ np.stack([u, v, np.ones_like(u)]).astype(float)
    points = (frame.camera_to_base[:3, :3] @ (rays * z) + frame.camera_to_base[:3, 3:4]).T
    pose = obs.extras["object_poses"]["carrot"]
    spec = driver.scene_spec.object("carrot")
    # Every back-projected pixel lies on the carrot's surface: distance to its axis segment = its radius.
    axis = matrix_from_quat(pose[3:7])[:, 0]
    t = np.clip((points - pose[:3]) @ axis, -spec.dims["half_length"], spec.dims["half_length"])
    radial = np.linalg.norm(points - (pose[:3] + t[:, None] * axis), axis=1)
    assert np.percentile(np.abs(radial - spec.dims["radius"]), 90) < 0.004
    assert np.linalg.norm(points.mean(axis=0) - pose[:3]) < 0.02


def test_same_seed_same_scene_and_first_observation() -> None:
    a, b = SimPiper(), SimPiper()
    try:
        for task in TASKS:
            oa = a.reset(EpisodeSpec(task, "position", 7))
            ob = b.reset(EpisodeSpec(task, "position", 7))
            for name, pose in oa.extras["object_poses"].items():
                assert np.array_equal(pose, ob.extras["object_poses"][name])
            assert np.array_equal(oa.cameras["front"].rgb, ob.cameras["front"].rgb)
            assert np.array_equal(oa.cameras["front"].depth_m, ob.cameras["front"].depth_m)
            assert np.array_equal(oa.joint_positions_rad, ob.joint_positions_rad)
        # The same driver, episodes in another order: the scene depends on (task, condition, seed) only.
        first = a.reset(EpisodeSpec("slot_pen", "id", 3)).extras["object_poses"]
        a.reset(EpisodeSpec("slot_pen", "id", 4))
        again = a.reset(EpisodeSpec("slot_pen", "id", 3)).extras["object_poses"]
        assert all(np.array_equal(first[k], again[k]) for k in first)
    finally:
        a.disconnect()
        b.disconnect()


def test_a_different_seed_jitters_positions_by_about_a_centimetre(driver: SimPiper) -> None:
    p0 = driver.reset(EpisodeSpec("stack_tape", "id", 0)).extras["object_poses"]
    p1 = driver.reset(EpisodeSpec("stack_tape", "id", 1)).extras["object_poses"]
    shifts = [float(np.linalg.norm(p0[k][:2] - p1[k][:2])) for k in p0]
    assert max(shifts) > 1e-3
    assert max(shifts) < 0.03


def test_position_shift_moves_the_carrot_about_15_cm(driver: SimPiper) -> None:
    base = driver.reset(EpisodeSpec("place_carrot", "id", 0)).extras["object_poses"]["carrot"]
    moved = driver.reset(EpisodeSpec("place_carrot", "position", 0)).extras["object_poses"]["carrot"]
    assert 0.12 < np.linalg.norm(base[:2] - moved[:2]) < 0.18


def test_conditions_change_what_they_say(driver: SimPiper) -> None:
    obs = driver.reset(EpisodeSpec("place_carrot", "task", 0))
    assert "sausage" in obs.instruction and "sausage" in obs.extras["object_poses"]
    obs = driver.reset(EpisodeSpec("remove_lid", "task", 0))
    assert obs.instruction.endswith(" Avoid the black cup.") and "black cup" in obs.extras["object_poses"]
    white = driver.reset(EpisodeSpec("slot_pen", "id", 0)).cameras["front"]
    black = driver.reset(EpisodeSpec("slot_pen", "background", 0)).cameras["front"]
    table_id = 0
    assert white.rgb[white.segmentation == table_id].mean() > 150
    assert black.rgb[black.segmentation == table_id].mean() < 60


def test_send_action_moves_the_arm_and_rejects_nan(driver: SimPiper) -> None:
    obs = driver.reset(EpisodeSpec("place_carrot", "id", 0))
    target = obs.joint_positions_rad + np.array([0.1, -0.05, 0.05, 0.0, 0.1, 0.2])
    for _ in range(10):
        driver.send_action(target, 0.0)
        driver.wait_for_next_tick()
    obs = driver.get_observation()
    assert np.abs(obs.joint_positions_rad - target).max() < 0.02
    assert obs.gripper_opening_m < 0.003
    assert obs.time_s == pytest.approx(1.0) and obs.extras["tick"] == 10
    with pytest.raises(ValueError, match="finite"):
        driver.send_action(np.full(6, np.nan), 0.0)


def test_expert_places_the_carrot(driver: SimPiper) -> None:
    outcome, ticks = run_expert_episode(driver, SimExpert(), EpisodeSpec("place_carrot", "id", 0))
    assert outcome.success, outcome.reason
    assert ticks < driver.max_ticks


def test_expert_chunks_are_absolute_targets_within_the_step_limit(driver: SimPiper) -> None:
    obs = driver.reset(EpisodeSpec("stack_tape", "id", 2))
    expert = SimExpert()
    chunks = expert.sample_chunks(obs, 3, 1.5, np.random.default_rng(0))
    assert chunks.shape == (3, expert.chunk_length, 7)
    assert np.array_equal(chunks[0], chunks[1])
    steps = np.abs(np.diff(np.vstack([obs.joint_positions_rad, chunks[0, :, :6]]), axis=0)).max()
    assert steps < driver.max_joint_step_rad


def test_expert_refuses_observations_without_privileged_extras(driver: SimPiper) -> None:
    obs = driver.reset(EpisodeSpec("place_carrot", "id", 0))
    obs.extras.clear()
    with pytest.raises(ValueError, match="privileged"):
        SimExpert().sample_chunks(obs, 1, 0.0, np.random.default_rng(0))


def test_config_validation_says_what_to_fix() -> None:
    with pytest.raises(ValueError, match="whole number of physics steps"):
        SimPiperConfig(control_rate_hz=7.0, physics_timestep_s=0.002)
    with pytest.raises(ValueError, match="image_width"):
        SimPiperConfig(image_width=4)


def test_unknown_task_lists_the_valid_ones(driver: SimPiper) -> None:
    with pytest.raises(ValueError, match="place_carrot"):
        driver.reset(EpisodeSpec("fold_laundry", "id", 0))


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("condition", CONDITIONS)
def test_expert_solves_every_task_and_condition(task: str, condition: str) -> None:
    assert evaluate_expert(task, condition, range(20)) >= 19
