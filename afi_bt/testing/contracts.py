"""The plugin contract kit: call these from a plugin package's own tests to check it keeps afi-bt's interfaces.

    from afi_bt.testing.contracts import check_vla_backbone
    def test_my_vla_keeps_the_contract():
        check_vla_backbone(MyVLA(MyVLAConfig()))

Each check raises AssertionError with a sentence that says what is wrong.
"""

from __future__ import annotations

import numpy as np

from afi_bt.interfaces import (
    AffordanceSubfield,
    KinematicsModel,
    PerceptionModel,
    RobotDriver,
    TaskDecomposer,
    VLABackbone,
)
from afi_bt.kinematics.piper_description import PIPER_HOME_RAD
from afi_bt.types import ACTION_DIM, CameraFrame, EpisodeSpec, Observation


def sample_observation(image_size: int = 32) -> Observation:
    """A plausible observation (home pose, blank front and wrist images, a flat depth image)."""
    n = image_size
    frame = CameraFrame(
        rgb=np.full((n, n, 3), 127, np.uint8),
        depth_m=np.ones((n, n), np.float32),
        intrinsics=np.array([[n, 0.0, n / 2], [0.0, n, n / 2], [0.0, 0.0, 1.0]]),
        camera_to_base=np.eye(4),
        segmentation=np.full((n, n), -1, np.int32),
    )
    return Observation(
        0.0,
        PIPER_HOME_RAD.copy(),
        0.07,
        {"front": frame, "wrist": frame},
        "Pick up the carrot and place it in the pot.",
    )


def check_vla_backbone(vla: object, observation: Observation | None = None) -> None:
    """K chunks of shape (K, H, 7), finite, reproducible from the rng, and `reset()` callable."""
    assert isinstance(vla, VLABackbone), f"{type(vla).__name__} lacks chunk_length / reset / sample_chunks"
    observation = observation or sample_observation()
    vla.reset()
    for k in (1, 3):
        chunks = np.asarray(vla.sample_chunks(observation, k, 1.0, np.random.default_rng(0)))
        assert chunks.shape == (k, vla.chunk_length, ACTION_DIM), (
            f"sample_chunks(K={k}) returned {chunks.shape}, expected ({k}, {vla.chunk_length}, {ACTION_DIM})"
        )
        assert np.all(np.isfinite(chunks)), "sample_chunks returned NaN or inf"
    a = np.asarray(vla.sample_chunks(observation, 2, 1.5, np.random.default_rng(7)))
    b = np.asarray(vla.sample_chunks(observation, 2, 1.5, np.random.default_rng(7)))
    assert np.allclose(a, b), "sample_chunks is not reproducible from the caller's rng"


def check_subfield(subfield: object, scene: object, grid: object) -> None:
    """An (N, N, N) float cost in [0, 1] on the given grid."""
    assert isinstance(subfield, AffordanceSubfield), f"{type(subfield).__name__} lacks compute(scene, grid)"
    cost = np.asarray(subfield.compute(scene, grid))  # type: ignore[arg-type]
    assert cost.shape == tuple(grid.shape), f"compute returned {cost.shape}, expected {grid.shape}"  # type: ignore[attr-defined]
    assert np.all(np.isfinite(cost)), "compute returned NaN or inf"
    assert cost.min() >= -1e-6 and cost.max() <= 1 + 1e-6, f"cost outside [0, 1]: {cost.min()}..{cost.max()}"


def check_perception(model: object, frame: CameraFrame, phrase: str = "nothing-like-this") -> None:
    """A bool (H, W) mask; an absent phrase gives an empty mask, not an error."""
    assert isinstance(model, PerceptionModel), f"{type(model).__name__} lacks segment(frame, phrase)"
    mask = np.asarray(model.segment(frame, phrase))
    assert mask.shape == frame.rgb.shape[:2], (
        f"mask {mask.shape} does not match the image {frame.rgb.shape[:2]}"
    )
    assert mask.dtype == bool, f"mask dtype is {mask.dtype}, expected bool"


def check_decomposer(decomposer: object, instruction: str) -> None:
    """At least one stage, each with a target phrase and a known ending."""
    assert isinstance(decomposer, TaskDecomposer), f"{type(decomposer).__name__} lacks decompose(instruction)"
    stages = decomposer.decompose(instruction)
    assert stages, f"no stages for {instruction!r}"
    for stage in stages:
        assert stage.target, f"stage {stage.name} has no target phrase"
        assert stage.done_when in ("grasped", "released", "never"), (
            f"stage {stage.name}: done_when {stage.done_when!r}"
        )


def check_kinematics(model: object, seed: int = 0) -> None:
    """Batched FK shapes; IK of an FK position comes back reached and in limits; a far point is not reached."""
    assert isinstance(model, KinematicsModel), f"{type(model).__name__} lacks the KinematicsModel methods"
    limits = np.asarray(model.joint_limits_rad)
    assert limits.shape == (6, 2), f"joint_limits_rad is {limits.shape}, expected (6, 2)"
    rng = np.random.default_rng(seed)
    q = rng.uniform(
        limits[:, 0] * 0.5 + limits[:, 1] * 0.5 - 0.3,
        limits[:, 0] * 0.5 + limits[:, 1] * 0.5 + 0.3,
        (4, 3, 6),
    )
    q = np.clip(q, limits[:, 0], limits[:, 1])
    positions = np.asarray(model.forward_positions(q))
    assert positions.shape == (4, 3, 3), f"forward_positions((4, 3, 6)) returned {positions.shape}"
    joints, reached, error = model.inverse_position(positions[0, 0], q[0, 1])
    assert reached, f"IK did not reach an FK position (error {error:.4f} m)"
    assert np.all(joints >= limits[:, 0] - 1e-9) and np.all(joints <= limits[:, 1] + 1e-9), (
        "IK left the joint limits"
    )
    _, reached, _ = model.inverse_position(np.array([3.0, 0.0, 0.0]), q[0, 0])
    assert not reached, "IK claims to reach a point 3 m away"


def check_robot_driver(driver: object, episode: EpisodeSpec | None = None) -> None:
    """connect/reset/observe/act/advance/stop work and the observation carries what the tree needs."""
    assert isinstance(driver, RobotDriver), f"{type(driver).__name__} lacks the RobotDriver methods"
    driver.connect()
    try:
        obs = driver.reset(episode or EpisodeSpec())
        assert np.asarray(obs.joint_positions_rad).shape == (6,), "joint_positions_rad must be (6,)"
        assert obs.instruction, "the observation carries no instruction"
        limits = np.asarray(driver.joint_limits_rad)
        assert limits.shape == (6, 2), "joint_limits_rad must be (6, 2)"
        assert driver.control_rate_hz > 0 and driver.max_joint_step_rad > 0
        driver.send_action(np.asarray(obs.joint_positions_rad), obs.gripper_opening_m)
        driver.wait_for_next_tick()
        later = driver.get_observation()
        assert later.time_s > obs.time_s, "time did not advance over a tick"
        driver.outcome()
    finally:
        driver.stop()
        driver.disconnect()
