"""The behaviours against test doubles: each one's statuses, blackboard writes and feedback."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from afi_bt.behaviours import BEHAVIOURS
from afi_bt.behaviours.base import NAMESPACE
from afi_bt.behaviours.execute import ExecuteVLA, ExecuteVLAParams
from afi_bt.behaviours.intervention import (
    Commit,
    ProbeSet,
    ProbeVLA,
    Rollback,
    SampleWaypoints,
    Score,
    WaypointPlan,
    Winner,
)
from afi_bt.behaviours.state import EpisodeEnd, ObserveState, StageTracker
from afi_bt.behaviours.trap import FixedStepTrigger, FixedStepTriggerParams, TrapMonitor, TrapMonitorParams
from afi_bt.context import AgentContext
from afi_bt.history import EEFHistory
from afi_bt.kinematics.piper_description import PIPER_HOME_RAD
from afi_bt.kinematics.piper_kinematics import PiperKinematics
from afi_bt.saf.field import AffordanceField
from afi_bt.saf.grid import VoxelGrid
from afi_bt.saf.scene import SceneGeometry
from afi_bt.testing.doubles import DoubleDecomposer, DoubleRobot, DoubleVLA, DoubleVLAConfig
from afi_bt.types import EpisodeSpec, Observation

KIN = PiperKinematics()


def context(**plugins: object) -> AgentContext:
    kinds = {"vla": "vla", "vla_b": "vla", "kinematics": "kinematics", "decomposer": "decomposer"}
    plugins.setdefault("kinematics", KIN)
    return AgentContext(plugins=dict(plugins), plugin_kinds={k: kinds[k] for k in plugins})


def put(key: str, value: object) -> None:
    py_trees.blackboard.Blackboard.set(NAMESPACE + key, value)


def get(key: str) -> object:
    return py_trees.blackboard.Blackboard.get(NAMESPACE + key)


def observation(
    joints: np.ndarray = PIPER_HOME_RAD, gripper: float = 0.07, time_s: float = 0.0
) -> Observation:
    robot = DoubleRobot()
    robot.reset(EpisodeSpec())
    obs = robot.get_observation()
    obs.joint_positions_rad, obs.gripper_opening_m, obs.time_s = np.array(joints, float), gripper, time_s
    return obs


def tick(behaviour: py_trees.behaviour.Behaviour) -> Status:
    behaviour.tick_once()
    return behaviour.status


def bowl_field(centre: np.ndarray) -> AffordanceField:
    """A field whose cost grows with the distance from `centre`: the minimum is where a human would put it."""
    grid = VoxelGrid(np.array([0.0, -0.45, 0.0]), np.array([0.7, 0.45, 0.5]), 32)
    d = np.linalg.norm(grid.centres() - centre, axis=-1)
    return AffordanceField(grid, (d / d.max()).astype(np.float32))


def test_every_behaviour_declares_its_ports_and_a_docstring():
    for name, cls in BEHAVIOURS.items():
        assert cls.__doc__ and cls.__doc__.strip(), name
        assert cls.READS or cls.WRITES, name


def test_observe_state_writes_the_eef_and_its_history():
    behaviour = ObserveState("observe", context=context())
    assert tick(behaviour) == Status.FAILURE and "no observation" in behaviour.feedback_message
    put("observation", observation())
    assert tick(behaviour) == Status.SUCCESS
    np.testing.assert_allclose(get("eef_position_m"), KIN.forward_positions(PIPER_HOME_RAD), atol=1e-9)
    assert len(get("eef_history")) == 1


def test_stage_tracker_advances_on_grasp_then_release():
    tracker = StageTracker("stages", context=context(decomposer=DoubleDecomposer()))
    put("observation", observation())
    put("last_action", np.append(PIPER_HOME_RAD, 0.07))
    assert tick(tracker) == Status.SUCCESS and get("stage_index") == 0
    # Closing on an object: the command is closed but the fingers stay 2 cm apart for the confirm ticks.
    put("last_action", np.append(PIPER_HOME_RAD, 0.0))
    put("observation", observation(gripper=0.02))
    for _ in range(5):
        tick(tracker)
    assert get("stage_index") == 1 and get("stage").target == "goal"
    put("last_action", np.append(PIPER_HOME_RAD, 0.07))
    put("observation", observation(gripper=0.06))
    for _ in range(5):
        tick(tracker)
    assert get("stage_index") == 2 and get("stage") is None


def _grip(tracker: StageTracker, command_m: float, opening_m: float) -> None:
    put("last_action", np.append(PIPER_HOME_RAD, command_m))
    put("observation", observation(gripper=opening_m))
    for _ in range(5):
        tick(tracker)


def test_stage_tracker_reads_a_release_away_from_the_place_target_as_a_drop():
    params = StageTracker.Params(release_radius_m=0.1)
    tracker = StageTracker("stages", params, context=context(decomposer=DoubleDecomposer()))
    put("observation", observation())
    put("last_action", np.append(PIPER_HOME_RAD, 0.07))
    tick(tracker)
    _grip(tracker, 0.0, 0.02)
    assert get("stage_index") == 1
    put("eef_position_m", np.array([0.3, 0.0, 0.1]))
    put("target_centroid_m", np.array([0.3, 0.25, 0.05]))  # the place target, 0.25 m away
    _grip(tracker, 0.07, 0.06)
    assert get("stage_index") == 0 and "dropped" in tracker.feedback_message  # pick it up again
    _grip(tracker, 0.0, 0.02)
    put("target_centroid_m", np.array([0.3, 0.05, 0.05]))  # now over the place target
    _grip(tracker, 0.07, 0.06)
    assert get("stage_index") == 2


def test_stage_tracker_ignores_a_grasp_that_closed_on_nothing():
    tracker = StageTracker("stages", context=context(decomposer=DoubleDecomposer()))
    put("observation", observation(gripper=0.0))
    put("last_action", np.append(PIPER_HOME_RAD, 0.0))
    for _ in range(5):
        tick(tracker)
    assert get("stage_index") == 0


def _history(positions: list[list[float]], dt_s: float = 0.1) -> EEFHistory:
    history = EEFHistory(100)
    for i, p in enumerate(positions):
        history.append(i * dt_s, np.array(p, float), PIPER_HOME_RAD + 0.01 * i)
    return history


def test_trap_monitor_fires_only_when_stuck_and_far():
    monitor = TrapMonitor("trap", TrapMonitorParams(window_s=1.0, eps_stuck_m=0.01, eps_far_m=0.08))
    put("eef_history", _history([[0.3, 0.0, 0.2]] * 15))
    put("target_centroid_m", np.array([0.3, 0.2, 0.05]))
    assert tick(monitor) == Status.SUCCESS
    assert get("intervention_count") == 1
    assert "trap" in monitor.feedback_message and "0.250" in monitor.feedback_message
    put("target_centroid_m", np.array([0.3, 0.02, 0.2]))  # stuck but near the target: grasping, not a trap
    assert tick(monitor) == Status.FAILURE


def test_trap_monitor_with_eps_joint_reads_turning_joints_as_work_not_a_trap():
    # _history turns every joint 0.01 rad per sample: 0.1 rad over the 1 s window while the TCP stands still.
    put("eef_history", _history([[0.3, 0.0, 0.2]] * 15))
    put("target_centroid_m", np.array([0.3, 0.2, 0.05]))
    working = TrapMonitor("trap", TrapMonitorParams(window_s=1.0, eps_joint_rad=0.05))
    assert tick(working) == Status.FAILURE and "working in place" in working.feedback_message
    assert get("trap").joint_motion_rad == pytest.approx(0.1)
    lenient = TrapMonitor("trap", TrapMonitorParams(window_s=1.0, eps_joint_rad=0.5))
    assert tick(lenient) == Status.SUCCESS


def test_trap_monitor_is_quiet_once_every_stage_is_done():
    monitor = TrapMonitor("trap", TrapMonitorParams(window_s=1.0))
    put("eef_history", _history([[0.3, 0.0, 0.2]] * 15))
    put("target_centroid_m", np.array([0.3, 0.3, 0.05]))  # stuck and far from the last stage's target
    put("stages", DoubleDecomposer().decompose("pick it, place it"))
    put("stage_index", 2)
    assert tick(monitor) == Status.FAILURE and "all stages done" in monitor.feedback_message
    put("stages", None)  # no stage tracking in the tree: the dual criterion alone decides
    put("stage_index", None)
    assert tick(monitor) == Status.SUCCESS


def test_trap_monitor_respects_max_interventions():
    monitor = TrapMonitor("trap", TrapMonitorParams(window_s=1.0, max_interventions=1))
    put("eef_history", _history([[0.3, 0.0, 0.2]] * 15))
    put("target_centroid_m", np.array([0.3, 0.3, 0.05]))
    put("intervention_count", 1)
    assert tick(monitor) == Status.FAILURE and "max 1" in monitor.feedback_message


def test_fixed_step_trigger_fires_once_at_its_step():
    ctx = context()
    trigger = FixedStepTrigger("fixed", FixedStepTriggerParams(at_step=3), context=ctx)
    fired = []
    for step in range(8):
        ctx.step = step
        fired.append(tick(trigger) == Status.SUCCESS)
    assert fired == [False, False, False, True, False, False, False, False]


def test_execute_vla_queries_every_n_steps_and_drops_its_chunk_when_preempted():
    vla = DoubleVLA(DoubleVLAConfig(chunk_length=6, offset_rad=0.01))
    calls = []
    original = vla.sample_chunks
    vla.sample_chunks = lambda *a, **k: calls.append(1) or original(*a, **k)  # type: ignore[method-assign]
    behaviour = ExecuteVLA("vla", ExecuteVLAParams(n_action_steps=4), context=context(vla=vla))
    put("observation", observation())
    statuses = [tick(behaviour) for _ in range(5)]
    assert statuses == [Status.RUNNING] * 5 and len(calls) == 2
    np.testing.assert_allclose(get("action")[0], PIPER_HOME_RAD[0] + 0.01)  # first step of the second chunk
    behaviour.stop(Status.INVALID)
    tick(behaviour)
    assert len(calls) == 3


def test_rollback_goes_to_the_lowest_cost_history_point():
    target = np.array([0.35, -0.1, 0.15])
    joints = [PIPER_HOME_RAD + np.array([0.05 * i, 0, 0, 0, 0, 0]) for i in range(6)]
    history = EEFHistory(50)
    for i, q in enumerate(joints):
        history.append(0.1 * i, KIN.forward_positions(q), q)
    field = bowl_field(target)
    costs = field.query(history.positions_m)
    best = int(np.argmin(costs))
    assert best == 0  # the oldest sample is nearest the target: a real move back
    put("eef_history", history)
    put("saf", field)
    put("observation", observation(joints[-1]))
    put("last_action", np.append(joints[-1], 0.07))
    rollback = Rollback("rollback", context=context())
    assert tick(rollback) == Status.RUNNING
    np.testing.assert_allclose(get("rollback").joints_rad, joints[best])
    put("observation", observation(joints[best]))
    assert tick(rollback) == Status.SUCCESS
    np.testing.assert_allclose(get("rollback_point_m"), history.positions_m[best])


def test_sample_waypoints_keeps_reachable_low_cost_points_near_the_centre():
    centre = KIN.forward_positions(PIPER_HOME_RAD)
    put("saf", bowl_field(centre + np.array([0.0, 0.08, -0.05])))
    put("rollback_point_m", centre)
    put("observation", observation())
    sampler = SampleWaypoints("waypoints", context=context())
    assert tick(sampler) == Status.SUCCESS
    plan: WaypointPlan = get("waypoints")
    assert 1 <= len(plan.positions_m) <= 10
    assert np.all(np.linalg.norm(plan.positions_m - centre, axis=1) <= 0.12 + 1e-9)
    np.testing.assert_allclose(KIN.forward_positions(plan.joints_rad), plan.positions_m, atol=0.006)


def test_sample_waypoints_stay_the_clearance_above_the_target():
    centre = KIN.forward_positions(PIPER_HOME_RAD)
    target = centre + np.array([0.0, 0.05, -0.1])
    put("saf", bowl_field(target))  # the cheapest points lie on the object itself
    put("rollback_point_m", centre)
    put("observation", observation())
    put("scene", SceneGeometry(np.zeros((0, 3)), target + np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.02]])))
    params = SampleWaypoints.Params(clearance_above_target_m=0.03)
    assert tick(SampleWaypoints("waypoints", params, context=context())) == Status.SUCCESS
    plan: WaypointPlan = get("waypoints")
    assert np.all(plan.positions_m[:, 2] >= target[2] + 0.02 + 0.03)  # above the highest target point
    put("scene", None)  # no target seen: only z_min_m holds
    assert tick(SampleWaypoints("waypoints", params, context=context())) == Status.SUCCESS
    assert np.min(get("waypoints").positions_m[:, 2]) < target[2] + 0.05


def test_sample_waypoints_centre_can_be_remapped_to_the_eef():
    sampler = SampleWaypoints("waypoints", context=context(), remap={"centre_m": "eef_position_m"})
    put("eef_position_m", KIN.forward_positions(PIPER_HOME_RAD))
    put("saf", bowl_field(np.array([0.3, 0.0, 0.2])))
    put("observation", observation())
    assert tick(sampler) == Status.SUCCESS


def test_probe_visits_each_waypoint_then_pools_both_vlas():
    plan = WaypointPlan(np.zeros((2, 3)), np.zeros(2), np.stack([PIPER_HOME_RAD, PIPER_HOME_RAD + 0.2]))
    put("waypoints", plan)
    put("observation", observation())
    put("last_action", np.append(PIPER_HOME_RAD, 0.07))
    ctx = context(vla=DoubleVLA(), vla_b=DoubleVLA(DoubleVLAConfig(chunk_length=5)))
    ctx.control_period_s = 0.1
    probe = ProbeVLA("probe", ProbeVLA.Params(vlas=["vla", "vla_b"], num_samples=3), context=ctx)
    assert tick(probe) == Status.RUNNING  # at waypoint 1 already: probed
    for _ in range(30):
        status = tick(probe)
        if status != Status.RUNNING:
            break
        put("observation", observation(get("action")[:6]))
        put("last_action", get("action"))
    assert status == Status.SUCCESS
    candidates: ProbeSet = get("candidates")
    assert candidates.chunks.shape == (2, 6, 5, 7)  # 2 waypoints x (3 + 3) samples x shortest H
    assert candidates.sources == ["vla"] * 3 + ["vla_b"] * 3


def test_score_picks_the_chunk_heading_into_low_cost():
    goal = KIN.forward_positions(PIPER_HOME_RAD + np.array([0.4, 0, 0, 0, 0, 0]))
    steps = np.linspace(0, 1, 10)[:, None]
    toward = PIPER_HOME_RAD + steps * np.array([0.4, 0, 0, 0, 0, 0])
    away = PIPER_HOME_RAD - steps * np.array([0.4, 0, 0, 0, 0, 0])
    nan = toward.copy()
    nan[3, 2] = np.nan
    chunks = np.stack([np.stack([away, toward]), np.stack([nan, away])])
    chunks = np.concatenate([chunks, np.full((2, 2, 10, 1), 0.07)], axis=-1)
    put("candidates", ProbeSet(chunks, np.stack([PIPER_HOME_RAD] * 2), np.zeros((2, 3)), ["vla", "vla"]))
    put("saf", bowl_field(goal))
    score = Score("score", context=context())
    assert tick(score) == Status.SUCCESS
    winner: Winner = get("winner")
    assert (winner.waypoint_index, winner.sample_index) == (0, 1)
    assert get("scores").rejected and (1, 0) in get("scores").rejected


def test_commit_returns_to_the_waypoint_executes_the_chunk_and_clears_the_history():
    chunk = np.concatenate([np.repeat(PIPER_HOME_RAD[None], 4, 0), np.full((4, 1), 0.07)], axis=1)
    put("winner", Winner(0, 0, 1.0, chunk, PIPER_HOME_RAD, "vla"))
    put("observation", observation())
    history = _history([[0.3, 0, 0.2]] * 5)
    put("eef_history", history)
    commit = Commit("commit", Commit.Params(execute_steps=3), context=context())
    assert [tick(commit) for _ in range(4)] == [Status.RUNNING] * 3 + [Status.SUCCESS]
    assert len(history) == 0


def test_episode_end_waits_for_all_stages_and_the_settling_time():
    end = EpisodeEnd("end", EpisodeEnd.Params(settle_s=0.5))
    put("stages", DoubleDecomposer().decompose(""))
    put("stage_index", 1)
    put("observation", observation(time_s=0.0))
    assert tick(end) == Status.FAILURE
    put("stage_index", 2)
    assert tick(end) == Status.FAILURE and "settling" in end.feedback_message
    put("observation", observation(time_s=0.6))
    assert tick(end) == Status.SUCCESS


def test_score_clamps_targets_just_past_a_limit_and_rejects_those_far_past():
    goal = KIN.forward_positions(PIPER_HOME_RAD)
    chunk = np.concatenate([np.repeat(PIPER_HOME_RAD[None], 5, 0), np.full((5, 1), 0.07)], axis=1)
    near, far = chunk.copy(), chunk.copy()
    near[:, 4] = 1.22 + 0.05  # J5 5 cm-rad past its limit: the safety filter would clamp it
    far[:, 4] = 1.22 + 0.5
    put(
        "candidates",
        ProbeSet(np.stack([near, far])[None], PIPER_HOME_RAD[None], np.zeros((1, 3)), ["vla"] * 2),
    )
    put("saf", bowl_field(goal))
    score = Score("score", Score.Params(clamp_within_rad=0.1), context=context())
    assert tick(score) == Status.SUCCESS
    winner: Winner = get("winner")
    assert winner.sample_index == 0 and winner.chunk[:, 4].max() == pytest.approx(1.22)
    assert (0, 1) in get("scores").rejected
