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

from afi_bt.behaviours.base import NAMESPACE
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
            (self.run_dir / name).write_text(json.dumps(payload, indent=2, default=_json_default), encoding="utf-8")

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
    for key in ("observation", "last_action", "action", "eef_position_m", "saf", "stage_index", "intervention_count"):
        client.register_key(key=NAMESPACE + key, access=Access.WRITE)
    return client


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
    """Run one episode of `root` on `robot`; always stops the arm and closes the log, even on Ctrl-C.

    The episode ends when the robot's success predicate has held for `success_hold_steps` ticks, when the tree's
    root stops running (SUCCESS or FAILURE), or after `max_steps` ticks.
    """
    if max_steps < 1:
        raise ValueError(f"max_steps must be at least 1, got {max_steps}")
    started = time.monotonic()
    log = TickLog(run_dir)
    context.control_period_s = 1.0 / robot.control_rate_hz
    safety: SafetyFilter | None = None
    bb = _runner_client()
    for key in list(py_trees.blackboard.Blackboard.storage):
        if key.startswith(NAMESPACE):
            del py_trees.blackboard.Blackboard.storage[key]
    steps, held, reason, success, interrupted = 0, 0, "step limit reached", False, False
    judged_by = "none"
    try:
        robot.connect()
        observation: Observation = robot.reset(episode)
        for instance_id, plugin in context.plugins.items():
            if context.plugin_kinds.get(instance_id) == "vla":
                plugin.reset()
        hold = np.append(np.asarray(observation.joint_positions_rad, dtype=float), observation.gripper_opening_m)
        safety = SafetyFilter(robot.joint_limits_rad, robot.max_joint_step_rad, stop=robot.stop, watchdog_s=watchdog_s)
        safety.start_from(hold[:6], float(hold[6]))
        bb.set(NAMESPACE + "last_action", hold)
        bb.set(NAMESPACE + "intervention_count", 0)
        for step in range(max_steps):
            context.step = step
            bb.set(NAMESPACE + "observation", observation)
            bb.set(NAMESPACE + "action", None)
            visited = list(root.tick())
            action = bb.get(NAMESPACE + "action")
            report = safety.filter(action if action is not None else bb.get(NAMESPACE + "last_action"))
            robot.send_action(report.joints_rad, report.gripper_opening_m)
            sent = np.append(report.joints_rad, report.gripper_opening_m)
            bb.set(NAMESPACE + "last_action", sent)
            record = _record(step, observation, root, visited, sent, report.notes, context)
            context.events.clear()
            log.write(record)
            if on_tick is not None:
                on_tick(record, root)
            steps = step + 1
            robot.wait_for_next_tick()
            observation = robot.get_observation()
            outcome = robot.outcome()
            if outcome is not None:
                judged_by = "simulator"
                held = held + 1 if outcome.success else 0
                success, reason = outcome.success, outcome.reason
                if held >= success_hold_steps:
                    break
            if root.status in (Status.SUCCESS, Status.FAILURE):
                reason = f"tree ended with {root.status.name}; {reason}"
                break
        else:
            reason = f"step limit {max_steps} reached; {reason}"
    except KeyboardInterrupt:
        interrupted, reason = True, "interrupted (Ctrl-C)"
        raise
    except BaseException as exc:
        interrupted, reason = True, f"aborted by {type(exc).__name__}: {exc}"
        raise
    finally:
        robot.stop()
        if safety is not None:
            safety.close()
        root.stop(Status.INVALID)
        result = EpisodeResult(
            success=bool(success and not interrupted),
            reason=reason,
            steps=steps,
            run_dir=str(run_dir) if run_dir is not None else None,
            judged_by=judged_by,
            interventions=int(py_trees.blackboard.Blackboard.storage.get(NAMESPACE + "intervention_count") or 0),
            wall_s=time.monotonic() - started,
            task=episode.task,
            condition=episode.condition,
            seed=episode.seed,
            interrupted=interrupted,
        )
        log.write_json("result.json", asdict(result))
        log.close()
    return result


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
