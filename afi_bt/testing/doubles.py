"""Idle plugins that do no work: for tests, the tick-overhead benchmark and trying a tree without a simulator.

Registered through `hookimpl`s in this module (pass it to `PluginRegistry(extra_modules=[...])`); names carry a
`double_` prefix so they never collide with real plugins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afi_bt.hookspecs import hookimpl
from afi_bt.kinematics.piper_description import PIPER_HOME_RAD, PIPER_JOINT_LIMITS_RAD, dh_tcp_position
from afi_bt.registry import PluginSpec
from afi_bt.types import CameraFrame, EpisodeOutcome, EpisodeSpec, FloatArray, Observation, Stage


@dataclass
class DoubleRobotConfig:
    """Parameters of the double robot.

    Attributes:
        control_rate_hz: ticks per second of simulated time.
        succeed_after_steps: report success after this many ticks (-1: never).
        image_size: width and height of its (blank) camera images.
    """

    control_rate_hz: float = 10.0
    succeed_after_steps: int = -1
    image_size: int = 8


class DoubleRobot:
    """A robot whose joints go exactly where they are told; blank images; success after N steps if asked."""

    max_joint_step_rad = 0.2

    def __init__(self, config: DoubleRobotConfig | None = None) -> None:
        self.config = config or DoubleRobotConfig()
        self.control_rate_hz = self.config.control_rate_hz
        self.joint_limits_rad = PIPER_JOINT_LIMITS_RAD.copy()
        self.sent: list[tuple[FloatArray, float]] = []
        self.stopped = 0
        self._joints = PIPER_HOME_RAD.copy()
        self._gripper = 0.07
        self._step = 0
        self._instruction = "Pick up the carrot and place it in the pot."
        n = self.config.image_size
        self._frame = CameraFrame(
            rgb=np.zeros((n, n, 3), np.uint8),
            depth_m=np.ones((n, n), np.float32),
            intrinsics=np.array([[n, 0, n / 2], [0, n, n / 2], [0, 0, 1.0]]),
            camera_to_base=np.eye(4),
        )

    def connect(self) -> None:
        pass

    def reset(self, episode: EpisodeSpec) -> Observation:
        self._joints, self._gripper, self._step = PIPER_HOME_RAD.copy(), 0.07, 0
        self._instruction = episode.instruction or self._instruction
        self.sent.clear()
        return self.get_observation()

    def get_observation(self) -> Observation:
        return Observation(
            self._step / self.control_rate_hz,
            self._joints.copy(),
            self._gripper,
            {"front": self._frame},
            self._instruction,
        )

    def send_action(self, joint_targets_rad: FloatArray, gripper_opening_m: float) -> None:
        self.sent.append((np.array(joint_targets_rad, dtype=float), float(gripper_opening_m)))
        self._joints, self._gripper = np.array(joint_targets_rad, dtype=float), float(gripper_opening_m)

    def wait_for_next_tick(self) -> None:
        self._step += 1

    def outcome(self) -> EpisodeOutcome | None:
        n = self.config.succeed_after_steps
        return EpisodeOutcome(n >= 0 and self._step >= n, f"double robot at step {self._step}")

    def stop(self) -> None:
        self.stopped += 1

    def disconnect(self) -> None:
        pass


@dataclass
class DoubleVLAConfig:
    """Parameters of the double VLA.

    Attributes:
        chunk_length: H of its chunks.
        offset_rad: each chunk moves joint 1 by this much per step from the observed configuration.
    """

    chunk_length: int = 8
    offset_rad: float = 0.0


class DoubleVLA:
    """Proposes chunks that hold (or drift joint 1 by `offset_rad` per step); sample k adds k * 1e-3 * noise_std."""

    def __init__(self, config: DoubleVLAConfig | None = None) -> None:
        self.config = config or DoubleVLAConfig()
        self.chunk_length = self.config.chunk_length
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def sample_chunks(
        self, observation: Observation, num_samples: int, noise_std: float, rng: np.random.Generator
    ) -> FloatArray:
        h = self.chunk_length
        base = np.append(observation.joint_positions_rad, observation.gripper_opening_m)
        chunk = np.repeat(base[None], h, axis=0)
        chunk[:, 0] += self.config.offset_rad * np.arange(1, h + 1)
        chunks = np.repeat(chunk[None], num_samples, axis=0)
        chunks[:, :, 0] += (np.arange(num_samples) * 1e-3 * noise_std)[:, None]
        return chunks


class DoublePerception:
    """Finds nothing (an empty mask), so a field update does no work."""

    def __init__(self, config: None = None) -> None:
        pass

    def segment(self, frame: CameraFrame, phrase: str) -> np.ndarray:
        return np.zeros(frame.rgb.shape[:2], bool)


class DoubleDecomposer:
    """Two stages, pick then place, whatever the instruction."""

    def __init__(self, config: None = None) -> None:
        pass

    def decompose(self, instruction: str) -> list[Stage]:
        return [
            Stage("pick_object", "pick", "object", (), "grasped"),
            Stage("place_object", "place", "goal", (), "released"),
        ]


class DoubleKinematics:
    """The Piper's modified-DH FK (numpy); IK is not needed by the doubles and reports failure."""

    joint_limits_rad = PIPER_JOINT_LIMITS_RAD

    def __init__(self, config: None = None) -> None:
        pass

    def forward_positions(self, joint_positions_rad: FloatArray) -> FloatArray:
        q = np.asarray(joint_positions_rad, dtype=float)
        flat = q.reshape(-1, 6)
        return np.array([dh_tcp_position(row) for row in flat]).reshape(*q.shape[:-1], 3)

    def forward_poses(self, joint_positions_rad: FloatArray) -> FloatArray:
        from afi_bt.kinematics.piper_description import FLANGE_TO_TCP_M, dh_flange_pose

        pose = dh_flange_pose(np.asarray(joint_positions_rad, dtype=float))
        pose[:3, 3] += FLANGE_TO_TCP_M * pose[:3, 2]
        return pose

    def inverse_position(
        self,
        target_position_m: FloatArray,
        seed_joint_positions_rad: FloatArray,
        target_orientation: FloatArray | None = None,
    ) -> tuple[FloatArray, bool, float]:
        error = float(np.linalg.norm(self.forward_positions(seed_joint_positions_rad) - target_position_m))
        return np.asarray(seed_joint_positions_rad, dtype=float), error < 1e-3, error


class DoubleSubfield:
    """A zero cost everywhere."""

    def __init__(self, config: None = None) -> None:
        pass

    def compute(self, scene: object, grid: object) -> FloatArray:
        return np.zeros(grid.shape, np.float32)  # type: ignore[attr-defined]


@hookimpl
def afi_robot_drivers() -> list[PluginSpec]:
    return [PluginSpec("double_robot", DoubleRobot, DoubleRobotConfig, "Test double: joints go where told.")]


@hookimpl
def afi_vla_backbones() -> list[PluginSpec]:
    return [PluginSpec("double_vla", DoubleVLA, DoubleVLAConfig, "Test double: holding chunks.")]


@hookimpl
def afi_perception_models() -> list[PluginSpec]:
    return [PluginSpec("double_perception", DoublePerception, None, "Test double: empty masks.")]


@hookimpl
def afi_task_decomposers() -> list[PluginSpec]:
    return [PluginSpec("double_decomposer", DoubleDecomposer, None, "Test double: pick then place.")]


@hookimpl
def afi_kinematics_models() -> list[PluginSpec]:
    return [PluginSpec("double_kinematics", DoubleKinematics, None, "Test double: DH FK, no IK.")]


@hookimpl
def afi_affordance_subfields() -> list[PluginSpec]:
    return [PluginSpec("double_subfield", DoubleSubfield, None, "Test double: zero cost.")]
