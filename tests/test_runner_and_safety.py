"""The episode runner and the safety filter: episodes end right, bad actions never reach the motors, Ctrl-C stops."""

from __future__ import annotations

import json
import time

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from afi_bt.behaviours.base import AFIBehaviour
from afi_bt.behaviours.execute import ExecuteVLA
from afi_bt.behaviours.intervention import Commit, ProbeVLA, Rollback, SampleWaypoints, Score
from afi_bt.behaviours.state import ObserveState
from afi_bt.behaviours.trap import FixedStepTrigger, FixedStepTriggerParams
from afi_bt.context import AgentContext
from afi_bt.kinematics.piper_description import PIPER_HOME_RAD, PIPER_JOINT_LIMITS_RAD
from afi_bt.kinematics.piper_kinematics import PiperKinematics
from afi_bt.report import read_ticks, write_report
from afi_bt.runner import run_episode
from afi_bt.saf.field import AffordanceField
from afi_bt.saf.grid import VoxelGrid
from afi_bt.safety import SafetyFilter
from afi_bt.testing.doubles import DoubleRobot, DoubleRobotConfig, DoubleVLA, DoubleVLAConfig
from afi_bt.types import EpisodeSpec

# -- safety filter ------------------------------------------------------------------------------------------------


def make_filter(**kw: object) -> SafetyFilter:
    f = SafetyFilter(PIPER_JOINT_LIMITS_RAD, 0.05, **kw)  # type: ignore[arg-type]
    f.start_from(PIPER_HOME_RAD, 0.07)
    return f


def test_nan_or_malformed_actions_hold_the_last_safe_command():
    f = make_filter()
    bad = np.append(PIPER_HOME_RAD, 0.07)
    bad[2] = np.nan
    for action in (bad, np.zeros(3), None):
        report = f.filter(action)
        np.testing.assert_array_equal(report.joints_rad, PIPER_HOME_RAD)
        assert report.gripper_opening_m == 0.07
    assert "rejected" in f.filter(bad).notes[0]


def test_joint_limits_and_speed_limits_are_enforced():
    f = make_filter()
    wild = np.append(PIPER_HOME_RAD + np.array([0, 10.0, 0, 0, 0, -0.01]), 0.5)
    report = f.filter(wild)
    assert report.joints_rad[1] == pytest.approx(
        PIPER_HOME_RAD[1] + 0.05
    )  # speed-limited step toward the limit
    assert report.joints_rad[5] == pytest.approx(PIPER_HOME_RAD[5] - 0.01)
    assert report.gripper_opening_m == pytest.approx(0.07)
    for _ in range(100):
        report = f.filter(wild)
    assert report.joints_rad[1] == pytest.approx(PIPER_JOINT_LIMITS_RAD[1, 1])
    assert any("clamped" in n for n in report.notes)


def test_watchdog_stops_the_arm_when_commands_stop_coming():
    stops = []
    f = make_filter(stop=lambda: stops.append(1), watchdog_s=0.1)
    f.filter(np.append(PIPER_HOME_RAD, 0.07))
    time.sleep(0.35)
    assert stops == [1] and f.tripped
    with pytest.raises(RuntimeError, match="watchdog"):
        f.filter(np.append(PIPER_HOME_RAD, 0.07))
    f.close()


# -- runner -------------------------------------------------------------------------------------------------------


def driving_tree(vla: object, robot: DoubleRobot) -> tuple[py_trees.behaviour.Behaviour, AgentContext]:
    ctx = AgentContext(plugins={"vla": vla, "robot": robot}, plugin_kinds={"vla": "vla", "robot": "robot"})
    return ExecuteVLA("Drive", ExecuteVLA.Params(n_action_steps=4), context=ctx), ctx


def test_episode_ends_when_success_holds_and_the_log_is_complete(tmp_path):
    robot = DoubleRobot(DoubleRobotConfig(succeed_after_steps=5))
    root, ctx = driving_tree(DoubleVLA(), robot)
    result = run_episode(root, ctx, robot, EpisodeSpec(seed=3), max_steps=50, run_dir=tmp_path)
    assert result.success and result.judged_by == "simulator"
    assert result.steps == 7  # success from step 5 on, held for 3 ticks
    ticks = read_ticks(tmp_path)
    assert len(ticks) == 7 and ticks[0]["nodes"]["Drive"][0] == "RUNNING"
    assert json.loads((tmp_path / "result.json").read_text())["success"] is True
    assert robot.stopped == 1


def test_step_limit_fails_the_episode():
    robot = DoubleRobot()
    root, ctx = driving_tree(DoubleVLA(), robot)
    result = run_episode(root, ctx, robot, EpisodeSpec(), max_steps=4)
    assert not result.success and result.steps == 4 and "step limit" in result.reason


class _NaNVLA(DoubleVLA):
    def sample_chunks(self, observation, num_samples, noise_std, rng):  # type: ignore[override]
        chunks = super().sample_chunks(observation, num_samples, noise_std, rng)
        chunks[:, ::2, 1] = np.nan
        return chunks


def test_nan_actions_never_reach_the_motors():
    robot = DoubleRobot()
    root, ctx = driving_tree(_NaNVLA(), robot)
    run_episode(root, ctx, robot, EpisodeSpec(), max_steps=10)
    sent = np.array([joints for joints, _ in robot.sent])
    assert len(sent) == 10 and np.all(np.isfinite(sent))


class _InterruptingVLA(DoubleVLA):
    def __init__(self, at_call: int) -> None:
        super().__init__(DoubleVLAConfig(chunk_length=2))
        self.calls, self.at_call = 0, at_call

    def sample_chunks(self, observation, num_samples, noise_std, rng):  # type: ignore[override]
        self.calls += 1
        if self.calls == self.at_call:
            raise KeyboardInterrupt
        return super().sample_chunks(observation, num_samples, noise_std, rng)


def test_ctrl_c_stops_the_arm_and_leaves_a_readable_log(tmp_path):
    robot = DoubleRobot()
    root, ctx = driving_tree(_InterruptingVLA(at_call=3), robot)
    with pytest.raises(KeyboardInterrupt):
        run_episode(root, ctx, robot, EpisodeSpec(), max_steps=50, run_dir=tmp_path)
    assert robot.stopped == 1
    assert len(read_ticks(tmp_path)) == 4  # two chunks of two steps, then Ctrl-C on the third query
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["interrupted"] and not result["success"] and "Ctrl-C" in result["reason"]


class _PutField(AFIBehaviour):
    """Writes a fixed SAF (low cost toward +y) and a target: stands in for UpdateSAF."""

    WRITES = {"saf": "field", "target_centroid_m": "target"}

    def __init__(self, name: str, target: np.ndarray, **kw: object) -> None:
        super().__init__(name, **kw)  # type: ignore[arg-type]
        grid = VoxelGrid(np.array([0.0, -0.45, 0.0]), np.array([0.7, 0.45, 0.5]), 24)
        d = np.linalg.norm(grid.centres() - target, axis=-1)
        self.field, self.target = AffordanceField(grid, (d / d.max()).astype(np.float32)), target

    def update(self) -> Status:
        self.bb.saf, self.bb.target_centroid_m = self.field, self.target
        return Status.SUCCESS


def test_a_whole_intervention_runs_through_the_runner_and_is_reported(tmp_path):
    kin = PiperKinematics()
    robot = DoubleRobot()
    vla = DoubleVLA(DoubleVLAConfig(chunk_length=6, offset_rad=0.02))
    ctx = AgentContext(
        plugins={"vla": vla, "robot": robot, "kinematics": kin},
        plugin_kinds={"vla": "vla", "robot": "robot", "kinematics": "kinematics"},
    )
    target = kin.forward_positions(PIPER_HOME_RAD) + np.array([0.0, 0.1, -0.05])
    intervene = py_trees.composites.Sequence("Intervene", memory=True)
    intervene.add_children(
        [
            FixedStepTrigger("Trigger", FixedStepTriggerParams(at_step=5), context=ctx),
            Rollback("Rollback", context=ctx),
            SampleWaypoints("Waypoints", SampleWaypoints.Params(count=3), context=ctx),
            ProbeVLA("Probe", ProbeVLA.Params(num_samples=2), context=ctx),
            Score("Score", context=ctx),
            Commit("Commit", Commit.Params(execute_steps=3), context=ctx),
        ]
    )
    act = py_trees.composites.Selector("Act", memory=False)
    act.add_children([intervene, ExecuteVLA("Drive", context=ctx)])
    root = py_trees.composites.Sequence("Root", memory=False)
    root.add_children([ObserveState("Observe", context=ctx), _PutField("Field", target, context=ctx), act])
    result = run_episode(root, ctx, robot, EpisodeSpec(), max_steps=120, run_dir=tmp_path)
    events = [e["kind"] for t in read_ticks(tmp_path) for e in t["events"]]
    assert events[:5] == ["trap", "rollback", "waypoints", "winner", "commit"], events
    assert result.interventions == 1
    figures = write_report(tmp_path)
    assert {f.name for f in figures} == {"saf_cost.png", "candidates.png"}


def test_a_tree_reused_for_a_second_episode_starts_afresh():
    from afi_bt.behaviours.state import StageTracker
    from afi_bt.testing.doubles import DoubleDecomposer

    robot = DoubleRobot()
    ctx = AgentContext(
        plugins={"vla": DoubleVLA(), "robot": robot, "decomposer": DoubleDecomposer()},
        plugin_kinds={"vla": "vla", "robot": "robot", "decomposer": "decomposer"},
    )
    root = py_trees.composites.Sequence("Root", memory=False)
    root.add_children([StageTracker("Stages", context=ctx), ExecuteVLA("Drive", context=ctx)])
    for seed in (0, 1):
        result = run_episode(root, ctx, robot, EpisodeSpec(seed=seed), max_steps=5)
        assert result.steps == 5 and not result.interrupted
