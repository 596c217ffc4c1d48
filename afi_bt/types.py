"""The data that flows between plugins: observations, camera frames, action chunks, stages, episode specs.

Units live in the names: metres (`_m`), radians (`_rad`), seconds (`_s`). Frames: every pose is in the robot
base frame (x forward, y left, z up) unless its name says otherwise. Cameras use the OpenCV convention
(x right, y down, z forward along the optical axis).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.floating[Any]]

#: Joints of the Piper arm (the gripper is separate).
NUM_ARM_JOINTS = 6
#: An action is 6 absolute joint targets (rad) followed by the gripper's total opening (m), as pi0 on the Piper.
ACTION_DIM = NUM_ARM_JOINTS + 1


@dataclass
class CameraFrame:
    """One camera's images at one instant, with what is needed to back-project them.

    Attributes:
        rgb: (H, W, 3) uint8 image.
        depth_m: (H, W) float32 depth along the optical axis in metres; 0 or NaN where invalid; None if the
            camera has no depth.
        intrinsics: (3, 3) pinhole matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels.
        camera_to_base: (4, 4) pose of the camera (OpenCV axes) in the robot base frame.
        segmentation: optional (H, W) int32 per-pixel object ids (simulators provide it; -1 = background).
        segment_labels: object id -> name (e.g. {3: "carrot"}), for the ids in `segmentation`.
    """

    rgb: NDArray[np.uint8]
    depth_m: NDArray[np.float32] | None
    intrinsics: FloatArray
    camera_to_base: FloatArray
    segmentation: NDArray[np.int32] | None = None
    segment_labels: dict[int, str] = field(default_factory=dict)


@dataclass
class Observation:
    """What a robot driver reports at one control tick.

    Attributes:
        time_s: seconds since the episode started.
        joint_positions_rad: (6,) measured arm joint angles.
        gripper_opening_m: measured total opening between the fingers (0 closed .. 0.07 open on the Piper).
        cameras: camera name ("front", "wrist", ...) -> frame.
        instruction: the task instruction in natural language.
        extras: driver-specific values (never needed by the tree; useful for logs).
    """

    time_s: float
    joint_positions_rad: FloatArray
    gripper_opening_m: float
    cameras: dict[str, CameraFrame]
    instruction: str
    extras: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeSpec:
    """What an episode is: the task, the test condition and the seed that fix its scene.

    A real robot ignores `task`, `condition`, `seed` and `layout_shift_m` (a human sets the scene) but still
    reports the instruction it was given.

    Attributes:
        layout_shift_m: a simulator moves the objects the position condition moves by this much (x, y) more;
            demonstration recordings use it to lay the task out in other places.
    """

    task: str = "place_carrot"
    condition: str = "id"
    seed: int = 0
    instruction: str | None = None
    layout_shift_m: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class EpisodeOutcome:
    """The verdict on an episode, judged from the simulator's state (never from what the tree believes).

    Attributes:
        success: the task's success predicate holds.
        reason: a human-readable why (e.g. "carrot 0.02 m inside the pot").
    """

    success: bool
    reason: str


@dataclass(frozen=True)
class Stage:
    """One sub-goal of an instruction, as a task decomposer produces it.

    Attributes:
        name: short identifier, e.g. "pick_carrot".
        action: the primitive: "pick", "place", "insert", "stack", "remove".
        target: the object phrase the SAF should attract to in this stage ("carrot", "pot").
        avoid: object phrases the SAF should repel from ("black cup").
        done_when: the gripper event that ends the stage: "grasped" (gripper closed on something) or
            "released" (gripper opened after holding) or "never".
    """

    name: str
    action: str
    target: str
    avoid: tuple[str, ...] = ()
    done_when: str = "never"
