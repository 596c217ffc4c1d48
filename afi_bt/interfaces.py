"""One small interface per plugin kind: what the engine calls, with the units it expects.

A plugin is a class built from a parameter dataclass (see `afi_bt.params`): `Plugin(config)`. The engine only
calls the methods below. Structural typing (Protocols): a plugin need not inherit from anything.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from afi_bt.types import CameraFrame, EpisodeOutcome, EpisodeSpec, FloatArray, Observation, Stage

if TYPE_CHECKING:
    from afi_bt.saf.grid import VoxelGrid
    from afi_bt.saf.scene import SceneGeometry


@runtime_checkable
class VLABackbone(Protocol):
    """A vision-language-action policy that proposes chunks of future actions.

    Actions are absolute: 6 joint targets in rad, then the gripper's total opening in m (`ACTION_DIM` = 7).
    """

    #: H, the number of future steps in one chunk.
    chunk_length: int

    def reset(self) -> None:
        """Forget any per-episode state. Called at the start of every episode."""

    def sample_chunks(
        self, observation: Observation, num_samples: int, noise_std: float, rng: np.random.Generator
    ) -> FloatArray:
        """Sample `num_samples` (K) action chunks for one observation in one batched call.

        Args:
            observation: the current observation (cameras, joints, instruction).
            num_samples: K, how many chunks to return.
            noise_std: standard deviation of the initial noise for flow/diffusion policies (the paper: 1.5
                while probing; 1.0 is the training distribution). Deterministic policies may ignore it.
            rng: the caller's generator, so that sampling is reproducible from the episode seed.

        Returns:
            (K, H, 7) float array of absolute joint targets (rad) and gripper openings (m).
        """
        ...


@runtime_checkable
class AffordanceSubfield(Protocol):
    """One term of the spatial affordance field: a cost over the voxel grid, lower = better."""

    def compute(self, scene: SceneGeometry, grid: VoxelGrid) -> FloatArray:
        """Return this subfield's cost on `grid` as an (N, N, N) float32 array normalised to [0, 1].

        Args:
            scene: point clouds (scene, stage target, avoid phrases) and the EEF position, in the base frame.
            grid: the voxel grid the field lives on (bounds, resolution, voxel centres).
        """
        ...


@runtime_checkable
class PerceptionModel(Protocol):
    """Open-vocabulary segmentation: an object phrase and an image in, a mask out."""

    def segment(self, frame: CameraFrame, phrase: str) -> np.ndarray:
        """Return an (H, W) bool mask of `phrase` ("carrot", "black cup") in `frame`; all False if absent."""
        ...


@runtime_checkable
class TaskDecomposer(Protocol):
    """Turns an instruction into the ordered stages whose targets the SAF follows."""

    def decompose(self, instruction: str) -> list[Stage]:
        """Return the stages of `instruction`, in order. Raise ValueError if it cannot be decomposed."""
        ...


@runtime_checkable
class KinematicsModel(Protocol):
    """Forward and inverse kinematics of one arm, batched."""

    #: (6, 2) lower and upper joint limits in rad.
    joint_limits_rad: FloatArray

    def forward_positions(self, joint_positions_rad: FloatArray) -> FloatArray:
        """Tool-centre-point positions (..., 3) in m, in the base frame, for joints (..., 6) in rad."""
        ...

    def forward_poses(self, joint_positions_rad: FloatArray) -> FloatArray:
        """Tool-centre-point poses (..., 4, 4) in the base frame; column 2 of the rotation is the tool axis."""
        ...

    def inverse_position(
        self,
        target_position_m: FloatArray,
        seed_joint_positions_rad: FloatArray,
        target_orientation: FloatArray | None = None,
    ) -> tuple[FloatArray, bool, float]:
        """Solve for joints (6,) that put the tool-centre point at `target_position_m` (3,), within limits.

        `target_orientation`, if given, is the (3,) direction the tool axis should point in (e.g. (0, 0, -1)
        for a top-down grasp); the solution must then match it within the solver's angular tolerance.

        Returns:
            (joints_rad, reached, error_m): `reached` is False when no in-limit solution lands within the
            solver's tolerance; callers must then not send `joints_rad` to the arm.
        """
        ...


@runtime_checkable
class RobotDriver(Protocol):
    """A robot arm with cameras, simulated or real (the LeRobot `Robot` surface, plus episodes).

    The engine never sends a command to a driver directly: `afi_bt.safety.SafetyFilter` sits in between and
    clamps joint limits and speed, rejects NaN, and stops the arm when the watchdog fires.
    """

    #: The control rate the driver expects ticks at, in Hz.
    control_rate_hz: float
    #: (6, 2) joint limits in rad that the safety filter enforces.
    joint_limits_rad: FloatArray
    #: Largest joint motion in one tick, rad (the safety filter's speed limit).
    max_joint_step_rad: float

    def connect(self) -> None:
        """Open the connection (bus, simulator). Idempotent."""

    def reset(self, episode: EpisodeSpec) -> Observation:
        """Start an episode: build or await the scene, home the arm, return the first observation."""
        ...

    def get_observation(self) -> Observation:
        """Read the current state and images."""
        ...

    def send_action(self, joint_targets_rad: FloatArray, gripper_opening_m: float) -> None:
        """Command absolute joint targets (6,) and the gripper opening. Already checked by the safety filter."""

    def wait_for_next_tick(self) -> None:
        """Advance to the next control tick: a simulator steps its physics, a real arm sleeps to the deadline."""

    def outcome(self) -> EpisodeOutcome | None:
        """The task's success predicate on the current state, or None where nobody can judge (a real arm)."""
        ...

    def stop(self) -> None:
        """Hold the arm where it is (called on Ctrl-C, exceptions and watchdog trips). Must not raise."""

    def disconnect(self) -> None:
        """Close the connection. Must not raise."""
