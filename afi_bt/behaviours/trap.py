"""Triggers of the intervention: the paper's memory-trap detector and the fixed-step ablation."""

from __future__ import annotations

from dataclasses import dataclass

from py_trees.common import Status

from afi_bt.afi.trap import detect_memory_trap
from afi_bt.behaviours.base import AFIBehaviour
from afi_bt.history import EEFHistory


@dataclass
class TrapMonitorParams:
    """Parameters of TrapMonitor (the paper's dual criterion).

    Attributes:
        window_s: the time window over which the EEF displacement is measured.
        eps_stuck_m: the EEF is stuck when it moved less than this over the window.
        eps_far_m: ... and it is trapped when it is stuck farther than this from the target centroid.
        max_interventions: interventions allowed per episode (then the VLA is left alone).
        eps_joint_rad: when > 0, a trap also needs every joint to have moved less than this over the window
            (wrist work in place, such as turning a held object, is not a trap); 0 = position only, as in the
            paper.
    """

    window_s: float = 1.5
    eps_stuck_m: float = 0.01
    eps_far_m: float = 0.08
    max_interventions: int = 3
    eps_joint_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.window_s <= 0 or self.eps_stuck_m <= 0 or self.eps_far_m <= 0:
            raise ValueError("window_s, eps_stuck_m and eps_far_m must be positive")
        if self.eps_joint_rad < 0:
            raise ValueError(f"eps_joint_rad must be >= 0 (0 = off), got {self.eps_joint_rad}")
        if self.max_interventions < 0:
            raise ValueError(f"max_interventions must be >= 0, got {self.max_interventions}")


class TrapMonitor(AFIBehaviour):
    """Detect a memory trap: stuck over the window while still far from the target.

    The window only looks back to the start of the current stage: the stillness of a grasp must not count as
    being stuck far from the place target that the stage change has just brought in.

    SUCCESS when a trap is detected (the intervention starts); FAILURE otherwise.
    """

    Params = TrapMonitorParams
    READS = {
        "eef_history": "EEFHistory of recent EEF positions",
        "target_centroid_m": "(3,) stage target centroid from the SAF",
        "intervention_count": "interventions so far this episode",
        "stage_index": "index of the current stage (the window restarts when it changes)",
        "stages": "the task's stages (no trap once all are done: nothing is left to steer toward)",
    }
    WRITES = {"trap": "the last TrapCheck", "intervention_count": "interventions so far this episode"}

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.reset_episode()

    def reset_episode(self) -> None:
        self._stage_index: int | None = None
        self._stage_start_s = float("-inf")

    def update(self) -> Status:
        history: EEFHistory | None = self.read("eef_history")
        target = self.read("target_centroid_m")
        count: int = self.read("intervention_count", 0)
        if history is None or len(history) < 2:
            self.say("no EEF history yet")
            return Status.FAILURE
        if count >= self.params.max_interventions:
            self.say(f"{count} interventions already (max {self.params.max_interventions}): VLA left alone")
            return Status.FAILURE
        stage_index, stages = self.read("stage_index"), self.read("stages")
        if stages is not None and stage_index is not None and stage_index >= len(stages):
            self.say("all stages done: no target left to be trapped away from")
            return Status.FAILURE
        times, positions, joints = history.arrays()
        if stage_index != self._stage_index:
            self._stage_index, self._stage_start_s = stage_index, float(times[-1])
        in_stage = times >= self._stage_start_s
        p = self.params
        check = detect_memory_trap(
            times[in_stage],
            positions[in_stage],
            target,
            p.window_s,
            p.eps_stuck_m,
            p.eps_far_m,
            joints_rad=joints[in_stage],
            eps_joint_rad=p.eps_joint_rad or None,
        )
        self.bb.trap = check
        if not check.trapped:
            self.say(check.reason)
            return Status.FAILURE
        self.bb.intervention_count = count + 1
        self.say(
            f"stuck for {p.window_s:.1f} s (moved {check.displacement_m:.3f} m < {p.eps_stuck_m}), "
            f"{check.distance_m:.3f} m from the target (> {p.eps_far_m}): trap"
        )
        self.context.emit(
            self.name,
            "trap",
            self.feedback_message,
            displacement_m=check.displacement_m,
            distance_m=check.distance_m,
        )
        return Status.SUCCESS


@dataclass
class FixedStepTriggerParams:
    """Parameters of FixedStepTrigger (the paper's fixed-step ablation).

    Attributes:
        at_step: the control step at which the intervention starts, once per episode.
    """

    at_step: int = 30

    def __post_init__(self) -> None:
        if self.at_step < 0:
            raise ValueError(f"at_step must be >= 0, got {self.at_step}")


class FixedStepTrigger(AFIBehaviour):
    """Start the intervention at a fixed step instead of detecting a trap.

    SUCCESS once, on the first tick at or after `at_step`; FAILURE on every other tick.
    """

    Params = FixedStepTriggerParams
    READS = {"intervention_count": "interventions so far this episode"}
    WRITES = {"intervention_count": "interventions so far this episode"}

    def update(self) -> Status:
        count: int = self.read("intervention_count", 0)
        step = self.context.step
        if count > 0 or step < self.params.at_step:
            self.say(
                f"step {step}: fixed trigger at {self.params.at_step} ({'fired' if count else 'waiting'})"
            )
            return Status.FAILURE
        self.bb.intervention_count = count + 1
        self.say(f"step {step} >= {self.params.at_step}: intervene")
        self.context.emit(self.name, "trap", self.feedback_message)
        return Status.SUCCESS
