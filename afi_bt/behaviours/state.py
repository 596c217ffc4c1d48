"""Supporting behaviours: the robot's state as the tree sees it, the task's stages, the end of an episode."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from py_trees.common import Status

from afi_bt.behaviours.base import AFIBehaviour
from afi_bt.context import plugin_ref
from afi_bt.history import EEFHistory
from afi_bt.types import Observation, Stage


@dataclass
class ObserveStateParams:
    """Parameters of ObserveState.

    Attributes:
        kinematics: the kinematics plugin instance that turns joints into the EEF position.
        history_capacity: how many recent EEF samples to keep for trap detection and rollback.
    """

    kinematics: str = plugin_ref("kinematics", "kinematics")
    history_capacity: int = 300

    def __post_init__(self) -> None:
        if self.history_capacity < 2:
            raise ValueError(f"history_capacity must be at least 2, got {self.history_capacity}")


class ObserveState(AFIBehaviour):
    """Compute the EEF position from the latest observation and append it to the history.

    SUCCESS every tick with an observation; FAILURE when the runner has not written one.
    """

    Params = ObserveStateParams
    READS = {"observation": "the robot driver's latest Observation (written by the runner)"}
    WRITES = {
        "eef_position_m": "(3,) tool-centre point in the base frame",
        "eef_history": "EEFHistory of recent (time, EEF position, joints)",
    }

    def initialise(self) -> None:
        if self.read("eef_history") is None:
            self.bb.eef_history = EEFHistory(self.params.history_capacity)

    def update(self) -> Status:
        observation: Observation | None = self.read("observation")
        if observation is None:
            self.say("no observation yet")
            return Status.FAILURE
        kinematics = self.context.plugin(self.params.kinematics, "kinematics")
        joints = np.asarray(observation.joint_positions_rad, dtype=float)
        eef = np.asarray(kinematics.forward_positions(joints), dtype=float).reshape(3)
        self.bb.eef_position_m = eef
        history: EEFHistory = self.bb.eef_history
        history.append(observation.time_s, eef, joints)
        self.say(f"EEF at ({eef[0]:.3f}, {eef[1]:.3f}, {eef[2]:.3f}) m, {len(history)} in history")
        return Status.SUCCESS


@dataclass
class StageTrackerParams:
    """Parameters of StageTracker.

    Attributes:
        decomposer: the task decomposer plugin instance that splits the instruction into stages.
        closed_command_m: a gripper command below this is a "close" command.
        open_command_m: a gripper command above this is an "open" command.
        holding_min_opening_m: measured opening above which closed fingers hold something (not each other).
        confirm_ticks: ticks a gripper event must persist before the stage changes.
        release_radius_m: a release ends a stage only this close (horizontally) to the stage target's centroid;
            farther away the object was dropped, and the tracker goes back to the stage that grasped it, so the
            field attracts to the object again. None: every release ends its stage.
    """

    decomposer: str = plugin_ref("decomposer", "decomposer")
    closed_command_m: float = 0.01
    open_command_m: float = 0.03
    holding_min_opening_m: float = 0.006
    confirm_ticks: int = 5
    release_radius_m: float | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.closed_command_m < self.open_command_m:
            raise ValueError("closed_command_m must be below open_command_m (both in metres, >= 0)")
        if self.confirm_ticks < 1:
            raise ValueError(f"confirm_ticks must be at least 1, got {self.confirm_ticks}")
        if self.release_radius_m is not None and not self.release_radius_m > 0:
            raise ValueError(f"release_radius_m must be > 0 m (or null), got {self.release_radius_m}")


class StageTracker(AFIBehaviour):
    """Follow the task's stages (pick carrot -> place in pot) from gripper events, so the SAF follows the stage.

    With `release_radius_m`, a release away from the place target is a drop and sends the tracker back to the
    stage that grasped the object.

    SUCCESS every tick once the instruction is decomposed; FAILURE if it cannot be decomposed.
    """

    Params = StageTrackerParams
    READS = {
        "observation": "latest Observation",
        "last_action": "(7,) action the runner last sent",
        "eef_position_m": "(3,) EEF position (where a release happened)",
        "target_centroid_m": "(3,) centroid of the stage target, from the last SAF build",
    }
    WRITES = {
        "stages": "list[Stage] from the decomposer",
        "stage_index": "index of the current stage (== len(stages) when all are done)",
        "stage": "the current Stage, or None when all are done",
    }

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.reset_episode()

    def reset_episode(self) -> None:
        self._instruction: str | None = None
        self._holding = False
        self._pending = 0

    def update(self) -> Status:
        observation: Observation | None = self.read("observation")
        if observation is None:
            self.say("no observation yet")
            return Status.FAILURE
        if observation.instruction != self._instruction:
            decomposer = self.context.plugin(self.params.decomposer, "decomposer")
            try:
                stages = decomposer.decompose(observation.instruction)
            except ValueError as exc:
                self.say(f"cannot decompose {observation.instruction!r}: {exc}")
                return Status.FAILURE
            self._instruction = observation.instruction
            self._holding, self._pending = False, 0
            self.bb.stages = stages
            self._set_stage(stages, 0)
        stages = self.bb.stages
        index: int = self.bb.stage_index
        if index >= len(stages):
            self.say("all stages done")
            return Status.SUCCESS
        stage = stages[index]
        event = self._gripper_event(observation)
        if event == "released" and stage.done_when == "released" and self._dropped(stages, index):
            index -= 1
            self._set_stage(stages, index)
            message = f"dropped away from '{stage.target}'; back to {stages[index].name}"
            self.context.emit(self.name, "stage", message, stage_index=index)
            self.say(f"released away from '{stage.target}': dropped; back to {stages[index].name}")
        elif event is not None and event == stage.done_when:
            index += 1
            self._set_stage(stages, index)
            nxt = stages[index].name if index < len(stages) else "done"
            self.context.emit(
                self.name, "stage", f"{stage.name} ended ({event}); now {nxt}", stage_index=index
            )
            self.say(f"stage {stage.name} ended on '{event}'; now {nxt}")
        else:
            self.say(
                f"stage {index + 1}/{len(stages)} {stage.name}: target '{stage.target}', ends when {stage.done_when}"
            )
        return Status.SUCCESS

    def _set_stage(self, stages: list[Stage], index: int) -> None:
        """Write the stage index and the stage it names (None past the last), which must always agree."""
        self.bb.stage_index = index
        self.bb.stage = stages[index] if index < len(stages) else None

    def _dropped(self, stages: list[Stage], index: int) -> bool:
        """A release farther than `release_radius_m` (horizontally) from the stage target's centroid, in a stage
        that follows a grasp (there is an object to pick up again)."""
        radius = self.params.release_radius_m
        eef, centroid = self.read("eef_position_m"), self.read("target_centroid_m")
        regrasp = index > 0 and stages[index - 1].done_when == "grasped"
        if radius is None or eef is None or centroid is None or not regrasp:
            return False
        offset = np.asarray(eef, dtype=float)[:2] - np.asarray(centroid, dtype=float)[:2]
        return bool(np.hypot(*offset) > radius)

    def _gripper_event(self, observation: Observation) -> str | None:
        """'grasped' when closed fingers stay apart on an object, 'released' when they open after holding."""
        action = self.read("last_action")
        if action is None:
            return None
        command = float(action[6])
        opening = float(observation.gripper_opening_m)
        if not self._holding:
            candidate = command < self.params.closed_command_m and opening > self.params.holding_min_opening_m
        else:
            candidate = command > self.params.open_command_m and opening > self.params.open_command_m * 0.5
        self._pending = self._pending + 1 if candidate else 0
        if self._pending < self.params.confirm_ticks:
            return None
        self._pending = 0
        self._holding = not self._holding
        return "grasped" if self._holding else "released"


@dataclass
class EpisodeEndParams:
    """Parameters of EpisodeEnd.

    Attributes:
        settle_s: seconds to wait after the last stage ends before declaring the episode over.
    """

    settle_s: float = 1.0

    def __post_init__(self) -> None:
        if self.settle_s < 0:
            raise ValueError(f"settle_s must be >= 0 s, got {self.settle_s}")


class EpisodeEnd(AFIBehaviour):
    """End the episode once every stage is done and the arm had time to settle.

    SUCCESS when the episode should end (it sets `episode_over`, the runner then asks the robot for the
    verdict); FAILURE otherwise, so a selector moves on to acting.
    """

    Params = EpisodeEndParams
    READS = {
        "stages": "list[Stage]",
        "stage_index": "index of the current stage",
        "observation": "latest Observation",
    }
    WRITES = {"episode_over": "True once the episode should end (the runner stops after this tick)"}

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.reset_episode()

    def reset_episode(self) -> None:
        self._done_since_s: float | None = None

    def update(self) -> Status:
        stages = self.read("stages")
        observation: Observation | None = self.read("observation")
        if not stages or observation is None or self.read("stage_index", 0) < len(stages):
            self._done_since_s = None
            self.say("stages remain")
            return Status.FAILURE
        if self._done_since_s is None:
            self._done_since_s = observation.time_s
        waited = observation.time_s - self._done_since_s
        if waited < self.params.settle_s:
            self.say(f"all stages done, settling {waited:.1f}/{self.params.settle_s:.1f} s")
            return Status.FAILURE
        self.say(f"all {len(stages)} stages done and settled: episode over")
        self.bb.episode_over = True
        return Status.SUCCESS
