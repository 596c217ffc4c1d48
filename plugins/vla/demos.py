"""Demonstrations for the default VLA: record the simulator's expert, store episodes as npz, load them for training.

Format (one directory):

    index.json                   what was recorded: {"format": "afi_demos/1", "fps", "image_size_px",
                                 "camera_names", "state_names", "action_names", "episodes": [{"file", "task",
                                 "condition", "seed", "instruction", "num_frames", "reason"[, "local",
                                 "layout_shift_m"]}, ...]}
    <task>_<condition>_<seed>.npz  one successful episode, arrays over its T control ticks:
        <camera> (T, S, S, 3) uint8   RGB of each camera in `camera_names`, resized to S = image_size_px
        state    (T, 7) float32       measured joints (rad) and gripper opening (m) at the tick
        action   (T, 7) float32       what the expert commanded right after that observation
                                      (6 absolute joint targets in rad, gripper opening in m)

`to_lerobot_dataset` converts such a directory into a LeRobotDataset v3 (keys `observation.images.<camera>`,
`observation.state`, `action`, `task`) for training LeRobot's own policies on the same demonstrations.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from afi_bt.types import EpisodeSpec, FloatArray, Observation

FORMAT = "afi_demos/1"
STATE_NAMES = ("joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6", "gripper_opening")
ACTION_NAMES = STATE_NAMES
TASKS = ("place_carrot", "remove_lid", "slot_pen", "stack_tape")


def resize_rgb(rgb: np.ndarray, size_px: int) -> np.ndarray:
    """An (H, W, 3) uint8 image resized to (size_px, size_px, 3) with area interpolation (a no-op if it fits)."""
    if rgb.shape[0] == size_px and rgb.shape[1] == size_px:
        return np.ascontiguousarray(rgb, dtype=np.uint8)
    return cv2.resize(np.ascontiguousarray(rgb), (size_px, size_px), interpolation=cv2.INTER_AREA)


def observation_state(observation: Observation) -> np.ndarray:
    """The proprioception vector (7,) float32: joints (rad) then gripper opening (m)."""
    return np.concatenate([observation.joint_positions_rad, [observation.gripper_opening_m]]).astype(
        np.float32
    )


def pick_position(extras: dict[str, Any]) -> FloatArray | None:
    """The position of the object to pick, where a simulator publishes its scene and object poses in `extras`."""
    scene, poses = extras.get("scene"), extras.get("object_poses")
    roles = getattr(scene, "roles", None)
    if roles is None or poses is None or roles.get("pick") not in poses:
        return None
    return np.asarray(poses[roles["pick"]], dtype=float)[:3]


#: Ticks `drive_near_pick` holds the goal after the move, so the servos settle.
NEAR_PICK_SETTLE_TICKS = 5


def drive_near_pick(
    driver: Any, obs: Observation, offset_m: FloatArray, yaw_offset_rad: float = 0.0, ticks: int = 20
) -> Observation:
    """Move the arm (joint-interpolated over `ticks`) to a top-down pose at `offset_m` from the object to pick.

    Where AFI's waypoints bring the arm: near the object, the tool pointing down. It uses the simulator's
    privileged object poses and the expert's IK, so it only runs on `sim_piper`. Returns the observation after
    the move.
    """
    from afi_bt.robots.sim_piper.expert import natural_yaw, reachable_pose, solve_ik, top_down

    target = pick_position(obs.extras)
    if target is None:
        raise ValueError("drive_near_pick needs a simulator that publishes its scene and object poses")
    near = target + np.asarray(offset_m, dtype=float).reshape(3)
    start = np.asarray(obs.joint_positions_rad, dtype=float)
    pose = reachable_pose(top_down(near, natural_yaw(near) + yaw_offset_rad), start)
    goal, _ = solve_ik(pose, start)
    for s in np.linspace(0.0, 1.0, ticks + 1)[1:]:
        driver.send_action(start + s * (goal - start), float(obs.gripper_opening_m))
        driver.wait_for_next_tick()
    for _ in range(NEAR_PICK_SETTLE_TICKS):
        driver.send_action(goal, float(obs.gripper_opening_m))
        driver.wait_for_next_tick()
    return driver.get_observation()


@dataclass
class EpisodeRecord:
    """One recorded episode, in memory (see the module docstring for the on-disk layout)."""

    task: str
    condition: str
    seed: int
    instruction: str
    images: dict[str, np.ndarray]
    state: np.ndarray
    action: np.ndarray
    success: bool
    reason: str
    layout_shift_m: tuple[float, float] = (0.0, 0.0)
    local: bool = False

    @property
    def file_name(self) -> str:
        return f"{self.task}_{self.condition}_{self.seed:05d}.npz"


@dataclass
class DemoRecordingConfig:
    """How to record expert demonstrations.

    Attributes:
        tasks: which tasks to record.
        demos_per_task: successful episodes to keep per task.
        task_demos: per-task counts that replace `demos_per_task` for the tasks they name (a hard task can be
            given more demonstrations than the others).
        condition: the scene condition; "id" (in distribution: the seed only adds the small reset jitter).
        first_seed: seeds run first_seed, first_seed + 1, ... until enough episodes succeed.
        max_attempts_per_task: give up on a task after this many episodes; 0 = three times the episodes wanted
            for the task.
        image_size_px: stored image side (square, area-resized).
        camera_names: cameras to store.
        max_steps: control ticks before an episode is cut off; 0 = the driver's episode length
            (`Observation.extras["max_ticks"]`, else 200).
        expert_replan_steps: steps of each expert chunk to execute before querying the expert again.
        settle_steps: ticks still recorded after the outcome first reports success (the policy sees the end).
        reset_jitter_m: the driver's reset jitter of object positions while recording (the evaluation scenes keep
            the driver's own setting). Human resets of real demonstrations vary by a few cm, and a policy only
            learns to look at the object where its position varies.
        perturbation_rad: DART-style noise (Laskey et al. 2017): a slowly varying offset with this standard
            deviation per joint is added to the joint targets that are *executed*, while the expert's clean
            targets are what is recorded; the policy so sees states off the expert's path, labelled with the
            way back. 0 = none.
        perturbed_fraction: share of episodes recorded with the perturbation (the others are clean).
        perturbation_ticks: time constant of the offset (an AR(1) process), control ticks.
        start_pose_jitter_rad: in perturbed episodes the arm is first driven (unrecorded) to a start pose this
            far (uniform, per joint) from where the reset left it, as a teleoperator leaves the arm anywhere.
        start_pose_ticks: control ticks given to reach that start pose.
        local_fraction: share of *local-skill* episodes. In one, the task's pick area is laid out elsewhere
            (a layout shift uniform in a disc of `local_layout_shift_m`), the arm is first driven, unrecorded,
            to a top-down pose near the object to pick (`local_start_xy_m` sideways at most, a height in
            `local_start_height_m` above it), and the expert finishes the task from there. This stands in for
            the broad pretraining of a real VLA: the skill to finish a task from near the object, wherever it
            is. The episodes from home all keep the training layout, so the way there stays memorised.
        local_layout_shift_m: radius of the layout shifts of local-skill episodes, m.
        local_layout_min_shift_m: inner radius: the layout shifts of local-skill episodes are drawn in the ring
            between this and `local_layout_shift_m`, so no local-skill episode lays the task out near its
            training position (0: the whole disc).
        local_start_xy_m: how far sideways from the object a local-skill episode may start, m.
        local_start_height_m: (low, high) start heights above the object's centre, m.
        local_start_ticks: control ticks given to reach the local start pose.
    """

    tasks: tuple[str, ...] = TASKS
    demos_per_task: int = 60
    task_demos: dict[str, int] = field(default_factory=dict)
    condition: str = "id"
    first_seed: int = 0
    max_attempts_per_task: int = 0
    image_size_px: int = 64
    camera_names: tuple[str, ...] = ("front", "wrist")
    max_steps: int = 0
    expert_replan_steps: int = 1
    settle_steps: int = 5
    reset_jitter_m: float = 0.01
    perturbation_rad: float = 0.0
    perturbed_fraction: float = 0.5
    perturbation_ticks: float = 8.0
    start_pose_jitter_rad: float = 0.0
    start_pose_ticks: int = 15
    local_fraction: float = 0.0
    local_layout_shift_m: float = 0.16
    local_layout_min_shift_m: float = 0.0
    local_start_xy_m: float = 0.03
    local_start_height_m: tuple[float, float] = (0.03, 0.1)
    local_start_ticks: int = 20

    def __post_init__(self) -> None:
        self.tasks = tuple(self.tasks)
        self.local_start_height_m = (float(self.local_start_height_m[0]), float(self.local_start_height_m[1]))
        self.camera_names = tuple(self.camera_names)
        self.task_demos = {str(task): int(count) for task, count in self.task_demos.items()}
        if self.demos_per_task < 1 or any(count < 1 for count in self.task_demos.values()):
            raise ValueError(
                f"demos_per_task and task_demos must be >= 1, got {self.demos_per_task}, {self.task_demos}"
            )
        unknown = sorted(set(self.task_demos) - set(self.tasks))
        if unknown:
            raise ValueError(f"task_demos names tasks not recorded: {unknown}; recorded: {list(self.tasks)}")
        if self.max_attempts_per_task and self.max_attempts_per_task < max(map(self.demos_for, self.tasks)):
            raise ValueError("max_attempts_per_task must be >= the episodes wanted for every task")
        if self.image_size_px < 16:
            raise ValueError(f"image_size_px must be >= 16, got {self.image_size_px}")
        if self.max_steps < 0 or self.expert_replan_steps < 1 or self.settle_steps < 0:
            raise ValueError("max_steps and settle_steps must be >= 0 and expert_replan_steps >= 1")
        if (
            self.perturbation_rad < 0
            or not 0.0 <= self.perturbed_fraction <= 1.0
            or self.perturbation_ticks < 1
        ):
            raise ValueError(
                "perturbation_rad must be >= 0, perturbed_fraction in [0, 1] and perturbation_ticks >= 1"
            )
        if self.start_pose_jitter_rad < 0 or self.start_pose_ticks < 1:
            raise ValueError("start_pose_jitter_rad must be >= 0 and start_pose_ticks >= 1")
        low, high = self.local_start_height_m
        if (
            not 0.0 <= self.local_fraction <= 1.0
            or self.local_layout_shift_m < 0
            or not 0 <= self.local_layout_min_shift_m <= self.local_layout_shift_m
            or self.local_start_xy_m < 0
            or not 0 < low <= high
            or self.local_start_ticks < 1
        ):
            raise ValueError(
                "local_fraction must be in [0, 1], local_layout_shift_m and local_start_xy_m >= 0, "
                "0 <= local_layout_min_shift_m <= local_layout_shift_m, "
                "local_start_height_m (low, high) with 0 < low <= high and local_start_ticks >= 1"
            )

    def demos_for(self, task: str) -> int:
        """Successful episodes to keep for `task`."""
        return self.task_demos.get(task, self.demos_per_task)

    def attempts_for(self, task: str) -> int:
        """Episodes to run for `task` at most before giving up."""
        return self.max_attempts_per_task or 3 * self.demos_for(task)

    def key(self) -> dict[str, Any]:
        """What must match for a cached directory to be reused."""
        key: dict[str, Any] = {
            "condition": self.condition,
            "image_size_px": self.image_size_px,
            "camera_names": list(self.camera_names),
            "max_steps": self.max_steps,
            "expert_replan_steps": self.expert_replan_steps,
            "settle_steps": self.settle_steps,
            "reset_jitter_m": self.reset_jitter_m,
            "perturbation_rad": self.perturbation_rad,
            "perturbed_fraction": self.perturbed_fraction,
            "perturbation_ticks": self.perturbation_ticks,
            "start_pose_jitter_rad": self.start_pose_jitter_rad,
            "start_pose_ticks": self.start_pose_ticks,
        }
        # Options added later enter the key only when set, so the caches recorded before they existed stay valid.
        if self.local_fraction > 0:
            key.update(
                local_fraction=self.local_fraction,
                local_layout_shift_m=self.local_layout_shift_m,
                local_start_xy_m=self.local_start_xy_m,
                local_start_height_m=list(self.local_start_height_m),
                local_start_ticks=self.local_start_ticks,
            )
            if self.local_layout_min_shift_m > 0:
                key["local_layout_min_shift_m"] = self.local_layout_min_shift_m
        return key


def _uniform_in_disc(
    rng: np.random.Generator, radius_m: float, inner_radius_m: float = 0.0
) -> tuple[float, float]:
    """A point drawn uniformly in the disc of `radius_m`, or in the ring outside `inner_radius_m`.

    The square root makes the density uniform in area.
    """
    angle, u = rng.uniform(0, 2 * np.pi), rng.uniform()
    if inner_radius_m > 0:
        radius = float(np.sqrt(inner_radius_m**2 + u * (radius_m**2 - inner_radius_m**2)))
    else:
        radius = radius_m * np.sqrt(u)  # the disc as before, bit for bit
    return float(radius * np.cos(angle)), float(radius * np.sin(angle))


def record_episode(
    driver: Any, expert: Any, spec: EpisodeSpec, config: DemoRecordingConfig, rng: np.random.Generator
) -> EpisodeRecord:
    """Run the expert closed loop for one episode and keep every (observation, commanded action) pair.

    The episode ends `settle_steps` ticks after the driver first reports success, or after the step budget.
    In a perturbed episode (drawn with `perturbed_fraction`) the arm may first be driven, unrecorded, to a
    jittered start pose, and the executed joint targets carry a slowly varying offset; the recorded action is
    always the expert's own.
    """
    perturbed = config.perturbation_rad > 0 or config.start_pose_jitter_rad > 0
    perturb = perturbed and rng.uniform() < config.perturbed_fraction
    # Drawn only when asked for, so recipes without local-skill episodes keep their random streams.
    local = config.local_fraction > 0 and rng.uniform() < config.local_fraction
    if local:
        shift = _uniform_in_disc(rng, config.local_layout_shift_m, config.local_layout_min_shift_m)
        spec = replace(spec, layout_shift_m=shift)
    decay = float(np.exp(-1.0 / config.perturbation_ticks))
    offset = np.zeros(6)
    obs = driver.reset(spec)
    expert.reset()
    max_steps = config.max_steps or int(obs.extras.get("max_ticks", 200))
    if local:
        near = np.array(
            [*_uniform_in_disc(rng, config.local_start_xy_m), rng.uniform(*config.local_start_height_m)]
        )
        obs = drive_near_pick(driver, obs, near, rng.uniform(-0.3, 0.3), config.local_start_ticks)
        max_steps -= config.local_start_ticks + NEAR_PICK_SETTLE_TICKS
    elif perturb and config.start_pose_jitter_rad > 0:
        j = config.start_pose_jitter_rad
        start = obs.joint_positions_rad + rng.uniform(-j, j, size=6)
        limits = np.asarray(driver.joint_limits_rad)
        start = np.clip(start, limits[:, 0], limits[:, 1])
        for _ in range(config.start_pose_ticks):
            driver.send_action(start, float(obs.gripper_opening_m))
            driver.wait_for_next_tick()
        obs = driver.get_observation()
        max_steps -= config.start_pose_ticks
    size = config.image_size_px
    images: dict[str, list[np.ndarray]] = {name: [] for name in config.camera_names}
    states: list[np.ndarray] = []
    actions: list[np.ndarray] = []
    success_step: int | None = None
    pending: list[np.ndarray] = []
    expert_error = ""
    step = 0
    while step < max_steps:
        if success_step is not None and step - success_step >= config.settle_steps:
            break
        if not pending:
            try:
                pending = list(expert.sample_chunks(obs, 1, 1.0, rng)[0][: config.expert_replan_steps])
            except (ValueError, RuntimeError) as exc:
                # A scripted expert refuses scenes it cannot solve; such an episode is simply not kept.
                expert_error = f"expert gave up at tick {step}: {exc}"
                break
        action = np.asarray(pending.pop(0), dtype=np.float32)
        for name in config.camera_names:
            images[name].append(resize_rgb(obs.cameras[name].rgb, size))
        states.append(observation_state(obs))
        actions.append(action)
        executed = action[:6].astype(np.float64)
        if perturb and config.perturbation_rad > 0:
            kick = config.perturbation_rad * rng.standard_normal(6)
            offset = decay * offset + np.sqrt(1.0 - decay**2) * kick  # stationary std: perturbation_rad
            executed = executed + offset
        driver.send_action(executed, float(action[6]))
        driver.wait_for_next_tick()
        obs = driver.get_observation()
        step += 1
        if success_step is None:
            outcome = driver.outcome()
            if outcome is not None and outcome.success:
                success_step = step
    final = driver.outcome()
    if expert_error or not actions:
        success_step = None
        reason = expert_error or "the expert commanded nothing"
    else:
        reason = final.reason if final is not None else "no outcome"
    return EpisodeRecord(
        task=spec.task,
        condition=spec.condition,
        seed=spec.seed,
        instruction=obs.instruction,
        images={k: np.asarray(v, dtype=np.uint8).reshape(-1, size, size, 3) for k, v in images.items()},
        state=np.asarray(states, dtype=np.float32).reshape(-1, 7),
        action=np.asarray(actions, dtype=np.float32).reshape(-1, 7),
        success=bool(success_step is not None and final is not None and final.success),
        reason=reason,
        layout_shift_m=spec.layout_shift_m,
        local=local,
    )


def save_episode(record: EpisodeRecord, directory: Path) -> Path:
    path = directory / record.file_name
    arrays: dict[str, Any] = {"state": record.state, "action": record.action, **record.images}
    np.savez_compressed(path, **arrays)
    return path


def _read_index(directory: Path, name: str = "index.json") -> dict[str, Any] | None:
    path = directory / name
    if not path.is_file():
        return None
    return json.loads(path.read_text())


def _write_index(directory: Path, index: dict[str, Any], name: str = "index.json") -> None:
    tmp = directory / (name + ".tmp")
    tmp.write_text(json.dumps(index, indent=1) + "\n")
    tmp.replace(directory / name)


def _shard_name(task: str) -> str:
    """Where a worker process keeps the index of the one task it records (merged into index.json at the end)."""
    return f"index.{task}.json"


def _new_index(config: DemoRecordingConfig) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "settings": config.key(),
        "fps": None,
        "image_size_px": config.image_size_px,
        "camera_names": list(config.camera_names),
        "state_names": list(STATE_NAMES),
        "action_names": list(ACTION_NAMES),
        "episodes": [],
        "failed": [],
    }


def _connected_driver(make_driver: Callable[[], Any], config: DemoRecordingConfig) -> Any:
    """A new driver, connected, once it is known to reset with the recording's jitter."""
    driver = make_driver()
    driver_jitter = getattr(getattr(driver, "config", None), "reset_jitter_m", None)
    if driver_jitter is not None and driver_jitter != config.reset_jitter_m:
        # The index would record one jitter while the scenes had another.
        raise ValueError(
            f"the driver resets with reset_jitter_m={driver_jitter} but the recording asks for "
            f"{config.reset_jitter_m}; create the driver with the recording's jitter"
        )
    driver.connect()
    return driver


def _record_task(
    out: Path,
    config: DemoRecordingConfig,
    task: str,
    driver: Any,
    expert: Any,
    index: dict[str, Any],
    index_name: str,
    progress: Callable[[int, str], None] | None,
) -> None:
    """Record `task` until it has `config.demos_for(task)` kept episodes; `index` is rewritten after each."""
    kept = [e for e in index["episodes"] if e["task"] == task and (out / e["file"]).is_file()]
    tried = {e["seed"] for e in kept} | {f["seed"] for f in index["failed"] if f["task"] == task}
    seed = config.first_seed
    attempts = len(tried)
    while len(kept) < config.demos_for(task):
        if attempts >= config.attempts_for(task):
            raise RuntimeError(
                f"the expert succeeded on only {len(kept)} of {attempts} '{task}' episodes; "
                f"raise max_attempts_per_task or fix the expert"
            )
        if seed in tried:
            seed += 1
            continue
        rng = np.random.default_rng([seed, 7])
        record = record_episode(driver, expert, EpisodeSpec(task, config.condition, seed), config, rng)
        attempts += 1
        if record.success:
            save_episode(record, out)
            entry = {
                "file": record.file_name,
                "task": task,
                "condition": config.condition,
                "seed": seed,
                "instruction": record.instruction,
                "num_frames": len(record.action),
                "reason": record.reason,
                **({"local": True, "layout_shift_m": list(record.layout_shift_m)} if record.local else {}),
            }
            index["episodes"].append(entry)
            kept.append(entry)
        else:
            index["failed"].append({"task": task, "seed": seed, "reason": record.reason})
        _write_index(out, index, index_name)
        if progress is not None:
            progress(len(index["episodes"]), f"{task} seed {seed}: {record.reason}")
        seed += 1


def _record_task_in_worker(
    job: tuple[Path, DemoRecordingConfig, str, Callable[[], Any], Callable[[], Any], dict[str, Any]],
) -> tuple[str, dict[str, Any]]:
    """One worker process: record one task into its own index shard, return the shard."""
    out, config, task, make_driver, make_expert, shard = job
    driver, expert = _connected_driver(make_driver, config), make_expert()
    shard["fps"] = float(driver.control_rate_hz)
    try:
        _record_task(out, config, task, driver, expert, shard, _shard_name(task), None)
    finally:
        driver.disconnect()
    return task, shard


def record_demonstrations(
    directory: str | Path,
    config: DemoRecordingConfig,
    make_driver: Callable[[], Any],
    make_expert: Callable[[], Any],
    progress: Callable[[int, str], None] | None = None,
    workers: int = 1,
) -> Path:
    """Record successful expert episodes into `directory`, reusing those already there with the same settings.

    Failed expert episodes are run but not kept. With `workers` > 1 the tasks are recorded in that many
    spawned processes (the factories must then be picklable: module-level functions or partials of them); each
    keeps its task's progress in `index.<task>.json` until all are merged into index.json in task order, so
    the result does not depend on the number of workers and an interrupted recording resumes either way.
    `progress(kept_in_all, message)` is called after every episode (after every task with workers). Raises
    RuntimeError when a task cannot reach `demos_for(task)` successes within `attempts_for(task)` seeds.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    index = _read_index(out)
    if index is None or index.get("format") != FORMAT or index.get("settings") != config.key():
        index = _new_index(config)
    # Shards a crashed multi-process recording left behind hold episodes the main index lacks.
    for task in config.tasks:
        shard = _read_index(out, _shard_name(task))
        if shard is not None and shard.get("format") == FORMAT and shard.get("settings") == config.key():
            known = {e["file"] for e in index["episodes"]}
            index["episodes"] += [e for e in shard["episodes"] if e["file"] not in known]
            index["failed"] += [f for f in shard["failed"] if f not in index["failed"]]
    if workers <= 1:
        driver, expert = _connected_driver(make_driver, config), make_expert()
        index["fps"] = float(driver.control_rate_hz)
        try:
            for task in config.tasks:
                _record_task(out, config, task, driver, expert, index, "index.json", progress)
        finally:
            driver.disconnect()
    else:
        import multiprocessing

        jobs = []
        for task in config.tasks:
            shard = _new_index(config)
            shard["episodes"] = [e for e in index["episodes"] if e["task"] == task]
            shard["failed"] = [f for f in index["failed"] if f["task"] == task]
            jobs.append((out, config, task, make_driver, make_expert, shard))
        shards: dict[str, dict[str, Any]] = {}
        # Spawned, not forked: no MuJoCo or torch state inherited from the parent.
        with multiprocessing.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for task, shard in pool.imap_unordered(_record_task_in_worker, jobs):
                shards[task] = shard
                if progress is not None:
                    done = sum(len(s["episodes"]) for s in shards.values())
                    progress(done, f"{task}: {len(shard['episodes'])} episodes")
        index["episodes"] = [e for task in config.tasks for e in shards[task]["episodes"]]
        index["failed"] = [f for task in config.tasks for f in shards[task]["failed"]]
        index["fps"] = shards[config.tasks[0]]["fps"]
    order = {task: i for i, task in enumerate(config.tasks)}
    index["episodes"].sort(key=lambda e: order.get(e["task"], len(order)))  # stable: seed order within a task
    _write_index(out, index)
    for task in config.tasks:
        (out / _shard_name(task)).unlink(missing_ok=True)
    return out


@dataclass
class DemoDataset:
    """All frames of a demonstration directory in memory, with the chunk targets training needs.

    Attributes:
        images: (N, C, S, S, 3) uint8, cameras in `camera_names` order.
        state: (N, 7) float32.
        action: (N, 7) float32.
        episode_of_frame: (N,) episode index of each frame.
        episode_end: (E,) one past each episode's last frame index (in N).
        instructions: (E,) instruction of each episode.
        tasks: (E,) task of each episode.
        camera_names: camera order of `images`.
    """

    images: np.ndarray
    state: np.ndarray
    action: np.ndarray
    episode_of_frame: np.ndarray
    episode_end: np.ndarray
    instructions: list[str]
    tasks: list[str]
    camera_names: tuple[str, ...]
    fps: float = 10.0
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.action)

    def chunk_indices(self, frames: np.ndarray, chunk_length: int) -> np.ndarray:
        """(B, H) frame indices of each frame's next H actions; past its episode's end the last action repeats."""
        ends = self.episode_end[self.episode_of_frame[frames]]
        return np.minimum(frames[:, None] + np.arange(chunk_length)[None, :], ends[:, None] - 1)

    def statistics(self) -> dict[str, FloatArray]:
        return {
            "state_mean": self.state.mean(0),
            "state_std": self.state.std(0),
            "action_mean": self.action.mean(0),
            "action_std": self.action.std(0),
        }


def load_demonstrations(directory: str | Path, camera_names: Sequence[str] | None = None) -> DemoDataset:
    """Read every episode listed in `directory/index.json` (in the listed order, so training is deterministic)."""
    root = Path(directory)
    index = _read_index(root)
    if index is None or index.get("format") != FORMAT:
        raise ValueError(f"{root} holds no {FORMAT} demonstrations (index.json missing or of another format)")
    cams = tuple(camera_names or index["camera_names"])
    missing = sorted(set(cams) - set(index["camera_names"]))
    if missing:
        raise ValueError(f"{root} has no images of cameras {missing}; it has {index['camera_names']}")
    images, states, actions, ep_of_frame, ends, instructions, tasks = [], [], [], [], [], [], []
    total = 0
    for e, entry in enumerate(index["episodes"]):
        with np.load(root / entry["file"]) as data:
            images.append(np.stack([data[c] for c in cams], axis=1))
            states.append(data["state"])
            actions.append(data["action"])
        n = len(actions[-1])
        total += n
        ep_of_frame.append(np.full(n, e, dtype=np.int64))
        ends.append(total)
        instructions.append(entry["instruction"])
        tasks.append(entry["task"])
    if not actions:
        raise ValueError(f"{root}/index.json lists no episodes")
    return DemoDataset(
        images=np.concatenate(images),
        state=np.concatenate(states).astype(np.float32),
        action=np.concatenate(actions).astype(np.float32),
        episode_of_frame=np.concatenate(ep_of_frame),
        episode_end=np.asarray(ends, dtype=np.int64),
        instructions=instructions,
        tasks=tasks,
        camera_names=cams,
        fps=float(index.get("fps") or 10.0),
        meta={k: v for k, v in index.items() if k not in ("episodes", "failed")},
    )


def to_lerobot_dataset(
    directory: str | Path, root: str | Path, repo_id: str = "local/afi_sim_piper", use_videos: bool = False
) -> Any:
    """Convert a demonstration directory into a LeRobotDataset v3 at `root` (no hub access); returns it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    src = Path(directory)
    index = _read_index(src)
    if index is None or index.get("format") != FORMAT:
        raise ValueError(f"{src} holds no {FORMAT} demonstrations")
    size = int(index["image_size_px"])
    image_dtype = "video" if use_videos else "image"
    features: dict[str, dict[str, Any]] = {
        f"observation.images.{c}": {
            "dtype": image_dtype,
            "shape": (size, size, 3),
            "names": ["height", "width", "channels"],
        }
        for c in index["camera_names"]
    }
    features["observation.state"] = {"dtype": "float32", "shape": (7,), "names": list(STATE_NAMES)}
    features["action"] = {"dtype": "float32", "shape": (7,), "names": list(ACTION_NAMES)}
    dataset = LeRobotDataset.create(
        repo_id=repo_id,
        fps=round(float(index["fps"])),
        features=features,
        root=root,
        robot_type="piper",
        use_videos=use_videos,
    )
    for entry in index["episodes"]:
        with np.load(src / entry["file"]) as data:
            arrays = {k: data[k] for k in data.files}
        for t in range(len(arrays["action"])):
            frame: dict[str, Any] = {f"observation.images.{c}": arrays[c][t] for c in index["camera_names"]}
            frame["observation.state"] = arrays["state"][t]
            frame["action"] = arrays["action"][t]
            frame["task"] = entry["instruction"]
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return dataset
