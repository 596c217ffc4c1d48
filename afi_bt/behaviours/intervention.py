"""The intervention branch: Rollback -> SampleWaypoints -> ProbeVLA -> Score -> Commit (paper Section 4.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from py_trees.common import Status

from afi_bt.afi.rollback import select_rollback_point
from afi_bt.afi.scorer import score_candidates
from afi_bt.afi.waypoints import sample_waypoints
from afi_bt.behaviours.base import AFIBehaviour
from afi_bt.context import plugin_ref, plugin_refs
from afi_bt.history import EEFHistory
from afi_bt.kinematics.piper_description import GRIPPER_MAX_OPENING_M
from afi_bt.motion import joint_distance_rad, step_toward
from afi_bt.types import FloatArray, Observation


@dataclass
class MoveParams:
    """How intervention moves travel in joint space.

    Attributes:
        max_joint_speed_rad_s: the fastest any joint moves during the move.
        tolerance_rad: a move has arrived when every joint is this close to its target.
        timeout_s: a move that has not arrived after this long fails.
    """

    max_joint_speed_rad_s: float = 1.0
    tolerance_rad: float = 0.03
    timeout_s: float = 6.0

    def __post_init__(self) -> None:
        if self.max_joint_speed_rad_s <= 0 or self.tolerance_rad <= 0 or self.timeout_s <= 0:
            raise ValueError("max_joint_speed_rad_s, tolerance_rad and timeout_s must be positive")


class _Mover(AFIBehaviour):
    """A behaviour that drives the arm to joint configurations over several ticks."""

    def _start_move(self) -> None:
        self._move_ticks = 0

    def _move(self, target_rad: FloatArray) -> Status:
        """One tick of a move to `target_rad`; SUCCESS when arrived, RUNNING on the way, FAILURE on timeout.

        The gripper opens while the stage still waits for a grasp (a grasp closed on the wrong spot must let go
        before the arm is moved to try elsewhere) and otherwise keeps its last command (holding stays holding).
        """
        observation: Observation = self.bb.observation
        current = np.asarray(observation.joint_positions_rad, dtype=float)
        if joint_distance_rad(current, target_rad) <= self.params.tolerance_rad:
            return Status.SUCCESS
        self._move_ticks += 1
        if self._move_ticks * self.context.control_period_s > self.params.timeout_s:
            return Status.FAILURE
        last = self.read("last_action")
        gripper = float(last[6]) if last is not None else float(observation.gripper_opening_m)
        stage = self.read("stage")
        if stage is not None and stage.done_when == "grasped":
            gripper = GRIPPER_MAX_OPENING_M
        step = self.params.max_joint_speed_rad_s * self.context.control_period_s
        last_joints = np.asarray(last[:6], dtype=float) if last is not None else current
        # Step from the last command, not the measurement, so the move does not stall under tracking lag.
        self.bb.action = np.append(step_toward(last_joints, target_rad, step), gripper)
        return Status.RUNNING


@dataclass
class RollbackTarget:
    """Where Rollback returns to: the lowest-cost recent EEF sample."""

    position_m: FloatArray
    joints_rad: FloatArray
    cost: float
    history_index: int


@dataclass
class RollbackParams(MoveParams):
    """Parameters of Rollback.

    Attributes:
        max_joint_speed_rad_s: the fastest any joint moves during the rollback.
        tolerance_rad: the rollback has arrived when every joint is this close to the recorded configuration.
        timeout_s: a rollback that has not arrived after this long fails.
    """


class Rollback(_Mover):
    """Return to the recent EEF position with the lowest SAF cost (argmin over the history buffer).

    RUNNING until the arm is there; SUCCESS on arrival (the rollback point is written); FAILURE without a
    field or history, or on timeout.
    """

    Params = RollbackParams
    READS = {
        "eef_history": "EEFHistory",
        "saf": "AffordanceField",
        "observation": "latest Observation",
        "last_action": "(7,) last action sent",
        "stage": "the current Stage (the gripper opens while a grasp is still to be made)",
    }
    WRITES = {
        "rollback": "RollbackTarget",
        "rollback_point_m": "(3,) where the rollback went (the waypoints' centre)",
        "action": "(7,) the action for this tick",
    }

    def initialise(self) -> None:
        self._start_move()
        self._target: RollbackTarget | None = None
        history: EEFHistory | None = self.read("eef_history")
        field = self.read("saf")
        if history is None or len(history) == 0 or field is None:
            return
        choice = select_rollback_point(history.positions_m, field)
        self._target = RollbackTarget(
            choice.position_m, history.joints_rad[choice.index], choice.cost, choice.index
        )
        self.bb.rollback = self._target
        self.bb.rollback_point_m = choice.position_m

    def update(self) -> Status:
        if self._target is None:
            self.say("no SAF or EEF history: cannot choose a rollback point")
            return Status.FAILURE
        t = self._target
        status = self._move(t.joints_rad)
        where = f"({t.position_m[0]:.3f}, {t.position_m[1]:.3f}, {t.position_m[2]:.3f}) m, cost {t.cost:.3f}"
        if status == Status.SUCCESS:
            self.say(f"rolled back to {where}")
            self.context.emit(
                self.name, "rollback", self.feedback_message, position_m=t.position_m.tolist(), cost=t.cost
            )
        elif status == Status.RUNNING:
            self.say(f"rolling back to {where}")
        else:
            self.say(f"rollback to {where} timed out after {self.params.timeout_s} s")
        return status


@dataclass
class WaypointPlan:
    """The sampled waypoints with their costs and reachable joint configurations."""

    positions_m: FloatArray
    costs: FloatArray
    joints_rad: FloatArray


@dataclass
class SampleWaypointsParams:
    """Parameters of SampleWaypoints.

    Attributes:
        kinematics: the kinematics plugin instance that solves IK for each waypoint.
        count: N, how many waypoints to keep.
        radius_m: r, the neighbourhood of the rollback point searched.
        min_separation_m: waypoints closer than this to a better one are skipped, so they do not collapse.
        num_candidates: random points of the neighbourhood evaluated on the field.
        z_min_m: no waypoint below this height (clear of the table).
        clearance_above_target_m: no waypoint lower than this above the highest point of the stage's target,
            so the fingers neither rest on the object nor get caught on it on the way between waypoints, and
            the policy is probed from above the object, where its local skill starts; None: `z_min_m` only.
        keep_tool_axis: solve each waypoint with the tool pointing as it does now, so the policy is probed from
            the kind of wrist pose it was trained on (position-only IK may twist the wrist into poses it never
            saw).
    """

    kinematics: str = plugin_ref("kinematics", "kinematics")
    count: int = 10
    radius_m: float = 0.12
    min_separation_m: float = 0.025
    num_candidates: int = 2000
    z_min_m: float = 0.05
    clearance_above_target_m: float | None = None
    keep_tool_axis: bool = True

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f"count must be at least 1, got {self.count}")
        if self.radius_m <= 0 or self.min_separation_m < 0:
            raise ValueError("radius_m must be positive and min_separation_m >= 0")
        if self.num_candidates < self.count:
            raise ValueError("num_candidates must be at least count")
        if self.clearance_above_target_m is not None and self.clearance_above_target_m < 0:
            raise ValueError(f"clearance_above_target_m must be >= 0 m, got {self.clearance_above_target_m}")


class SampleWaypoints(AFIBehaviour):
    """Sample the N lowest-cost points within radius r of the rollback point; keep those the arm can reach.

    SUCCESS with at least one reachable waypoint written; FAILURE otherwise (every rejection is in the feedback).
    """

    Params = SampleWaypointsParams
    READS = {
        "saf": "AffordanceField",
        "centre_m": "(3,) centre of the search (the rollback point; remap to eef_position_m without rollback)",
        "observation": "latest Observation",
        "scene": "the SceneGeometry of the field (its target points set the clearance floor)",
    }
    WRITES = {"waypoints": "WaypointPlan"}
    DEFAULT_KEYS = {"centre_m": "rollback_point_m"}

    def update(self) -> Status:
        field, centre = self.read("saf"), self.read("centre_m")
        observation: Observation | None = self.read("observation")
        if field is None or centre is None or observation is None:
            self.say("need a SAF, a centre and an observation to sample waypoints")
            return Status.FAILURE
        p = self.params
        z_floor = self._floor_m()
        sampled = sample_waypoints(
            field, np.asarray(centre), p.radius_m, p.count, self.context.rng,
            min_separation_m=p.min_separation_m, num_candidates=p.num_candidates, z_min_m=z_floor,
        )  # fmt: skip
        kinematics = self.context.plugin(p.kinematics, "kinematics")
        seed = np.asarray(observation.joint_positions_rad, dtype=float)
        axis = np.asarray(kinematics.forward_poses(seed))[:3, 2] if p.keep_tool_axis else None
        keep, joints, unreachable = [], [], 0
        for i, position in enumerate(sampled.positions_m):
            solution, reached, _error_m = kinematics.inverse_position(position, seed, axis)
            if reached:
                keep.append(i)
                joints.append(solution)
            else:
                unreachable += 1
        if not keep:
            self.say(
                f"none of {len(sampled.positions_m)} waypoints within {p.radius_m} m above z {z_floor:.3f} m "
                "is reachable"
            )
            return Status.FAILURE
        plan = WaypointPlan(sampled.positions_m[keep], sampled.costs[keep], np.array(joints))
        self.bb.waypoints = plan
        self.say(
            f"{len(keep)} waypoints within {p.radius_m} m, costs {plan.costs.min():.3f}..{plan.costs.max():.3f}"
            + (f" ({unreachable} unreachable dropped)" if unreachable else "")
        )
        self.context.emit(
            self.name, "waypoints", self.feedback_message, positions_m=plan.positions_m.tolist()
        )
        return Status.SUCCESS

    def _floor_m(self) -> float:
        """The lowest waypoint height: `z_min_m`, raised to clear the target's top when a clearance is set."""
        p = self.params
        scene = self.read("scene")
        if p.clearance_above_target_m is None or scene is None or len(scene.target_points_m) == 0:
            return p.z_min_m
        top = float(np.max(scene.target_points_m[:, 2]))
        return max(p.z_min_m, top + p.clearance_above_target_m)


@dataclass
class ProbeSet:
    """What ProbeVLA gathered: K chunks from each VLA at each visited waypoint.

    Attributes:
        chunks: (N, K_total, H, 7) action chunks (K_total = K x number of VLAs).
        waypoint_joints_rad: (N, 6) the configuration each row was sampled at.
        waypoint_positions_m: (N, 3) the waypoints themselves.
        sources: the VLA instance of each of the K_total columns.
    """

    chunks: FloatArray
    waypoint_joints_rad: FloatArray
    waypoint_positions_m: FloatArray
    sources: list[str]


@dataclass
class ProbeVLAParams(MoveParams):
    """Parameters of ProbeVLA.

    Attributes:
        vlas: VLA plugin instances to probe; their chunks are pooled for the scorer (an ensemble with two).
        num_samples: K, chunks sampled from each VLA at each waypoint.
        noise_std: initial noise of flow policies while probing (the paper: 1.5, for diverse proposals).
        max_joint_speed_rad_s: the fastest any joint moves between waypoints.
        tolerance_rad: a waypoint is reached when every joint is this close.
        timeout_s: a waypoint not reached after this long is skipped.
    """

    vlas: list[str] = plugin_refs("vla", lambda: ["vla"])
    num_samples: int = 8
    noise_std: float = 1.5

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.vlas:
            raise ValueError("vlas must name at least one VLA instance")
        if self.num_samples < 1:
            raise ValueError(f"num_samples must be at least 1, got {self.num_samples}")


class ProbeVLA(_Mover):
    """Visit each waypoint, observe, and sample K chunks from each VLA there.

    RUNNING while visiting; SUCCESS when every reachable waypoint was probed (ProbeSet written); FAILURE when
    none could be probed.
    """

    Params = ProbeVLAParams
    READS = {
        "waypoints": "WaypointPlan",
        "observation": "latest Observation",
        "last_action": "(7,) last action",
        "stage": "the current Stage (the gripper opens while a grasp is still to be made)",
    }
    WRITES = {"candidates": "ProbeSet", "action": "(7,) the action for this tick"}

    def initialise(self) -> None:
        self._index = 0
        self._rows: list[np.ndarray] = []
        self._visited: list[int] = []
        self._start_move()

    def update(self) -> Status:
        plan: WaypointPlan | None = self.read("waypoints")
        if plan is None:
            self.say("no waypoints to probe")
            return Status.FAILURE
        while self._index < len(plan.joints_rad):
            status = self._move(plan.joints_rad[self._index])
            if status == Status.RUNNING:
                self.say(f"moving to waypoint {self._index + 1}/{len(plan.joints_rad)}")
                return Status.RUNNING
            if status == Status.SUCCESS:
                self._probe_here()
                self._visited.append(self._index)
            self._index += 1
            self._start_move()
            if status == Status.SUCCESS:
                self.say(f"probed waypoint {self._index}/{len(plan.joints_rad)}")
                return Status.RUNNING  # the next waypoint starts next tick, from a fresh observation
        if not self._visited:
            self.say("no waypoint could be reached to probe")
            return Status.FAILURE
        h = min(row.shape[1] for row in self._rows)
        chunks = np.stack([row[:, :h] for row in self._rows])
        sources = [v for v in self.params.vlas for _ in range(self.params.num_samples)]
        self.bb.candidates = ProbeSet(
            chunks, plan.joints_rad[self._visited], plan.positions_m[self._visited], sources
        )
        self.say(f"probed {len(self._visited)} waypoints x {chunks.shape[1]} chunks of {h} steps")
        return Status.SUCCESS

    def _probe_here(self) -> None:
        observation: Observation = self.bb.observation
        pooled = [
            np.asarray(
                self.context.plugin(vla, "vla").sample_chunks(
                    observation, self.params.num_samples, self.params.noise_std, self.context.rng
                )
            )
            for vla in self.params.vlas
        ]
        h = min(c.shape[1] for c in pooled)
        self._rows.append(np.concatenate([c[:, :h] for c in pooled], axis=0))


@dataclass
class Winner:
    """The chunk the scorer chose and where it was sampled."""

    waypoint_index: int
    sample_index: int
    cost: float
    chunk: FloatArray
    waypoint_joints_rad: FloatArray
    source: str


@dataclass
class ScoreParams:
    """Parameters of Score.

    Attributes:
        kinematics: the kinematics plugin instance whose FK turns chunks into EEF trajectories.
        clamp_within_rad: joint targets at most this far beyond a limit are clamped to it before scoring
            (the safety filter clamps them the same way on the arm, so the clamped path is the one scored);
            farther out, the chunk is rejected. 0 rejects every out-of-limit chunk.
    """

    kinematics: str = plugin_ref("kinematics", "kinematics")
    clamp_within_rad: float = 0.1

    def __post_init__(self) -> None:
        if self.clamp_within_rad < 0:
            raise ValueError(f"clamp_within_rad must be >= 0, got {self.clamp_within_rad}")


class Score(AFIBehaviour):
    """Score every probed chunk by the cumulative SAF cost of its EEF trajectory; pick the argmin over N x K.

    SUCCESS with the winner written; FAILURE when every candidate was rejected (NaN, out of limits).
    """

    Params = ScoreParams
    READS = {"candidates": "ProbeSet", "saf": "AffordanceField"}
    WRITES = {"winner": "Winner", "scores": "ScoreResult of the last scoring round"}

    def update(self) -> Status:
        probe: ProbeSet | None = self.read("candidates")
        field = self.read("saf")
        if probe is None or field is None:
            self.say("need candidates and a SAF to score")
            return Status.FAILURE
        kinematics = self.context.plugin(self.params.kinematics, "kinematics")
        limits = np.asarray(kinematics.joint_limits_rad, dtype=float)
        chunks = probe.chunks.copy()
        joints, near = chunks[..., :6], self.params.clamp_within_rad
        inside = (joints >= limits[:, 0] - near) & (joints <= limits[:, 1] + near)
        joints[...] = np.where(inside, np.clip(joints, limits[:, 0], limits[:, 1]), joints)
        result = score_candidates(chunks, kinematics.forward_positions, field, limits)
        self.bb.scores = result
        total = int(np.prod(result.costs.shape))
        if result.best_index is None:
            self.say(f"all {total} candidates rejected: {next(iter(result.rejected.values()), '?')}")
            return Status.FAILURE
        i, k = result.best_index
        self.bb.winner = Winner(
            i, k, float(result.best_cost), chunks[i, k], probe.waypoint_joints_rad[i], probe.sources[k]
        )
        self.say(
            f"winner: waypoint {i + 1}, sample {k + 1} ({probe.sources[k]}), cost {result.best_cost:.2f} "
            f"of {total - len(result.rejected)} valid ({len(result.rejected)} rejected)"
        )
        # The probed EEF trajectories go into the log once per intervention, for the report's candidate picture.
        trajectories = np.asarray(kinematics.forward_positions(chunks[..., :6]))
        self.context.emit(
            self.name, "winner", self.feedback_message, waypoint=i, sample=k, cost=float(result.best_cost),
            trajectories_m=np.round(trajectories, 4).tolist(), costs=np.round(result.costs, 4).tolist(),
            waypoints_m=np.round(probe.waypoint_positions_m, 4).tolist(),
        )  # fmt: skip
        return Status.SUCCESS


@dataclass
class CommitParams(MoveParams):
    """Parameters of Commit.

    Attributes:
        execute_steps: steps of the winning chunk to execute before handing control back (0 = all of it).
        max_joint_speed_rad_s: the fastest any joint moves back to the winner's waypoint.
        tolerance_rad: the waypoint is reached when every joint is this close.
        timeout_s: a return to the waypoint that has not arrived after this long fails.
    """

    execute_steps: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.execute_steps < 0:
            raise ValueError(f"execute_steps must be >= 0, got {self.execute_steps}")


class Commit(_Mover):
    """Go to the winner's waypoint, execute its chunk, then hand control back to the VLA.

    RUNNING until the chunk is executed; SUCCESS then (the EEF history restarts, so the trap window is
    fresh); FAILURE without a winner or when the waypoint cannot be reached.
    """

    Params = CommitParams
    READS = {
        "winner": "Winner",
        "observation": "latest Observation",
        "last_action": "(7,) last action",
        "stage": "the current Stage (the gripper opens while a grasp is still to be made)",
        "eef_history": "EEFHistory (cleared when the commit ends)",
    }
    WRITES = {"action": "(7,) the action for this tick"}

    def initialise(self) -> None:
        self._start_move()
        self._arrived = False
        self._step = 0

    def update(self) -> Status:
        winner: Winner | None = self.read("winner")
        if winner is None:
            self.say("no winner to commit to")
            return Status.FAILURE
        if not self._arrived:
            status = self._move(winner.waypoint_joints_rad)
            if status == Status.FAILURE:
                self.say(
                    f"could not return to waypoint {winner.waypoint_index + 1} within {self.params.timeout_s} s"
                )
                return Status.FAILURE
            if status == Status.RUNNING:
                self.say(f"returning to waypoint {winner.waypoint_index + 1}")
                return Status.RUNNING
            self._arrived = True
        steps = self.params.execute_steps or len(winner.chunk)
        steps = min(steps, len(winner.chunk))
        if self._step < steps:
            self.bb.action = winner.chunk[self._step]
            self._step += 1
            self.say(f"executing winner step {self._step}/{steps} (cost {winner.cost:.2f})")
            return Status.RUNNING
        history: EEFHistory | None = self.read("eef_history")
        if history is not None:
            history.clear()
        self.say(f"committed {steps} steps of the winner; control back to the VLA")
        self.context.emit(self.name, "commit", self.feedback_message)
        return Status.SUCCESS
