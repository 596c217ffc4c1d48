"""The episode runner: ticks a tree at the control rate against a robot driver, logs every tick, always stops the arm."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Access, Status

from afi_bt.behaviours.base import NAMESPACE, AFIBehaviour
from afi_bt.context import AgentContext
from afi_bt.interfaces import RobotDriver
from afi_bt.safety import SafetyFilter
from afi_bt.types import EpisodeSpec, Observation


@dataclass
class TickRecord:
    """One line of the tick log (`ticks.jsonl`)."""

    step: int
    time_s: float
    tree_status: str
    nodes: dict[str, list[str]]
    action: list[float]
    safety: list[str]
    eef_position_m: list[float] | None
    saf_cost: float | None
    stage_index: int | None
    events: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class EpisodeResult:
    """How an episode ended. `success` comes from the robot's own judgement (the simulator's state).

    Attributes:
        success: the task's success predicate held (False when nobody can judge).
        reason: why the episode ended and the predicate's explanation.
        steps: control ticks run.
        run_dir: where the logs are (None when not logging).
        judged_by: "simulator" when the driver judged, "none" for a robot that cannot.
        interventions: how many times the intervention branch started.
        wall_s: wall-clock seconds of the episode.
        interrupted: the run was stopped by Ctrl-C or an exception.
    """

    success: bool
    reason: str
    steps: int
    run_dir: str | None
    judged_by: str
    interventions: int
    wall_s: float
    task: str
    condition: str
    seed: int
    interrupted: bool = False


class TickLog:
    """Writes `ticks.jsonl` line by line (flushed each tick, so an interrupted run stays readable)."""

    def __init__(self, run_dir: Path | None) -> None:
        self.run_dir = run_dir
        self._file = None
        if run_dir is not None:
            run_dir.mkdir(parents=True, exist_ok=True)
            self._file = open(run_dir / "ticks.jsonl", "w", encoding="utf-8")  # noqa: SIM115

    def write(self, record: TickRecord) -> None:
        if self._file is not None:
            self._file.write(json.dumps(asdict(record), default=_json_default) + "\n")
            self._file.flush()

    def write_json(self, name: str, payload: Any) -> None:
        if self.run_dir is not None:
            (self.run_dir / name).write_text(
                json.dumps(payload, indent=2, default=_json_default), encoding="utf-8"
            )

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def _runner_client() -> py_trees.blackboard.Client:
    client = py_trees.blackboard.Client(name="EpisodeRunner")
    for key in (
        "observation",
        "last_action",
        "action",
        "eef_position_m",
        "saf",
        "stage_index",
        "intervention_count",
    ):
        client.register_key(key=NAMESPACE + key, access=Access.WRITE)
    return client


class EpisodeRun:
    """One episode, tick by tick: `start()`, then `tick()` until it returns False, then `finish()`.

    `run_episode` drives it in a loop; `afi step` drives it from the keyboard. `finish()` always stops the arm
    and closes the log, so call it in a `finally`.

    The episode ends when the robot's success predicate has held for `success_hold_steps` ticks, when a
    behaviour writes `/afi/episode_over` (EpisodeEnd does), or after `max_steps` ticks.
    """

    def __init__(
        self,
        root: py_trees.behaviour.Behaviour,
        context: AgentContext,
        robot: RobotDriver,
        episode: EpisodeSpec,
        max_steps: int,
        run_dir: Path | None = None,
        watchdog_s: float | None = 2.0,
        success_hold_steps: int = 3,
    ) -> None:
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        self.root, self.context, self.robot, self.episode = root, context, robot, episode
        self.max_steps, self.run_dir, self.success_hold_steps = max_steps, run_dir, success_hold_steps
        self.watchdog_s = watchdog_s
        self.log = TickLog(run_dir)
        self.safety: SafetyFilter | None = None
        self.bb = _runner_client()
        self.steps, self.held, self.success, self.judged_by = 0, 0, False, "none"
        self.reason = "not started"
        self.observation: Observation | None = None
        self._started = time.monotonic()

    def start(self) -> Observation:
        """Reset the robot and the VLAs, clear the blackboard, anchor the safety filter at the measured state."""
        self.context.control_period_s = 1.0 / self.robot.control_rate_hz
        storage = py_trees.blackboard.Blackboard.storage
        for key in [k for k in storage if k.startswith(NAMESPACE)]:
            del storage[key]
        self.robot.connect()
        self.observation = observation = self.robot.reset(self.episode)
        for instance_id, plugin in self.context.plugins.items():
            if self.context.plugin_kinds.get(instance_id) == "vla":
                plugin.reset()
        for node in self.root.iterate():
            if isinstance(node, AFIBehaviour):
                node.reset_episode()
        hold = np.append(
            np.asarray(observation.joint_positions_rad, dtype=float), observation.gripper_opening_m
        )
        self.safety = SafetyFilter(
            self.robot.joint_limits_rad,
            self.robot.max_joint_step_rad,
            stop=self.robot.stop,
            watchdog_s=self.watchdog_s,
        )
        self.safety.start_from(hold[:6], float(hold[6]))
        self.bb.set(NAMESPACE + "last_action", hold)
        self.bb.set(NAMESPACE + "intervention_count", 0)
        self.reason = f"step limit {self.max_steps} reached"
        return observation

    def tick(self) -> TickRecord | None:
        """One control tick: tick the tree, filter and send its action, advance the robot, judge. None when over."""
        if self.observation is None or self.safety is None:
            raise RuntimeError("EpisodeRun.start() must be called before tick()")
        if self.steps >= self.max_steps:
            return None
        bb, context = self.bb, self.context
        context.step = step = self.steps
        bb.set(NAMESPACE + "observation", self.observation)
        bb.set(NAMESPACE + "action", None)
        visited = list(self.root.tick())
        action = bb.get(NAMESPACE + "action")
        report = self.safety.filter(action if action is not None else bb.get(NAMESPACE + "last_action"))
        self.robot.send_action(report.joints_rad, report.gripper_opening_m)
        sent = np.append(report.joints_rad, report.gripper_opening_m)
        bb.set(NAMESPACE + "last_action", sent)
        record = _record(step, self.observation, self.root, visited, sent, report.notes, context)
        context.events.clear()
        self.log.write(record)
        self.steps = step + 1
        self.robot.wait_for_next_tick()
        self.observation = self.robot.get_observation()
        outcome = self.robot.outcome()
        if outcome is not None:
            self.judged_by = "simulator"
            self.held = self.held + 1 if outcome.success else 0
            self.success = outcome.success
            self.reason = (
                outcome.reason
                if self.steps < self.max_steps
                else f"step limit {self.max_steps}; {outcome.reason}"
            )
        return record

    @property
    def over(self) -> bool:
        # The root finishing a tick is no reason to stop (trees are ticked afresh every control step, and a
        # finished intervention returns SUCCESS); a behaviour ends the episode by writing `episode_over`.
        return (
            self.steps >= self.max_steps
            or self.held >= self.success_hold_steps
            or bool(py_trees.blackboard.Blackboard.storage.get(NAMESPACE + "episode_over"))
        )

    def finish(self, interrupted_by: BaseException | None = None) -> EpisodeResult:
        """Stop the arm, close the log and write result.json. Safe to call after any failure."""
        try:
            self.robot.stop()
        finally:
            if self.safety is not None:
                self.safety.close()
            self.root.stop(Status.INVALID)
            if py_trees.blackboard.Blackboard.storage.get(NAMESPACE + "episode_over"):
                self.reason = f"the tree ended the episode; {self.reason}"
            if interrupted_by is not None:
                kind = "interrupted (Ctrl-C)" if isinstance(interrupted_by, KeyboardInterrupt) else (
                    f"aborted by {type(interrupted_by).__name__}: {interrupted_by}"
                )  # fmt: skip
                self.reason = kind
            count = py_trees.blackboard.Blackboard.storage.get(NAMESPACE + "intervention_count") or 0
            result = EpisodeResult(
                success=bool(self.success and interrupted_by is None),
                reason=self.reason,
                steps=self.steps,
                run_dir=str(self.run_dir) if self.run_dir is not None else None,
                judged_by=self.judged_by,
                interventions=int(count),
                wall_s=time.monotonic() - self._started,
                task=self.episode.task,
                condition=self.episode.condition,
                seed=self.episode.seed,
                interrupted=interrupted_by is not None,
            )
            self.log.write_json("result.json", asdict(result))
            self.log.close()
        return result


def run_episode(
    root: py_trees.behaviour.Behaviour,
    context: AgentContext,
    robot: RobotDriver,
    episode: EpisodeSpec,
    max_steps: int,
    run_dir: Path | None = None,
    watchdog_s: float | None = 2.0,
    success_hold_steps: int = 3,
    on_tick: Callable[[TickRecord, py_trees.behaviour.Behaviour], None] | None = None,
) -> EpisodeResult:
    """Run one episode of `root` on `robot`; always stops the arm and closes the log, even on Ctrl-C."""
    run = EpisodeRun(root, context, robot, episode, max_steps, run_dir, watchdog_s, success_hold_steps)
    try:
        run.start()
        while not run.over:
            record = run.tick()
            if record is not None and on_tick is not None:
                on_tick(record, root)
    except BaseException as exc:
        run.finish(interrupted_by=exc)
        raise
    return run.finish()


def _record(
    step: int,
    observation: Observation,
    root: py_trees.behaviour.Behaviour,
    visited: list[py_trees.behaviour.Behaviour],
    action: np.ndarray,
    notes: list[str],
    context: AgentContext,
) -> TickRecord:
    storage = py_trees.blackboard.Blackboard.storage
    eef = storage.get(NAMESPACE + "eef_position_m")
    field_ = storage.get(NAMESPACE + "saf")
    cost = float(field_.query(np.asarray(eef))) if field_ is not None and eef is not None else None
    return TickRecord(
        step=step,
        time_s=observation.time_s,
        tree_status=root.status.name,
        nodes={n.name: [n.status.name, n.feedback_message] for n in visited if not n.children},
        action=[float(v) for v in action],
        safety=notes,
        eef_position_m=[float(v) for v in eef] if eef is not None else None,
        saf_cost=cost,
        stage_index=storage.get(NAMESPACE + "stage_index"),
        events=[asdict(e) for e in context.events],
    )
