"""The simulated Piper robot driver: a MuJoCo tabletop stepped at the control rate, judged from its own state."""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from afi_bt.kinematics.piper_description import GRIPPER_MAX_OPENING_M, PIPER_HOME_RAD, PIPER_JOINT_LIMITS_RAD  # noqa: E402
from afi_bt.robots.sim_piper.cameras import CameraRig, CameraSetup  # noqa: E402
from afi_bt.robots.sim_piper.config_sim_piper import SimPiperConfig  # noqa: E402
from afi_bt.robots.sim_piper.model import (  # noqa: E402
    ARM_BODY_NAMES,
    ARM_JOINT_NAMES,
    FINGER_JOINT_NAMES,
    FINGER_PAD_GEOMS,
    FRONT_CAMERA,
    TCP_SITE,
    WRIST_CAMERA,
    FrontCameraPlacement,
    build_scene_xml,
)
from afi_bt.robots.sim_piper.tasks import (  # noqa: E402
    SceneSpec,
    SceneState,
    build_scene_spec,
    geometry_key,
    judge,
    scene_objects_mjcf,
)
from afi_bt.types import EpisodeOutcome, EpisodeSpec, FloatArray, Observation  # noqa: E402

#: Object ids in segmentation images: the table and the robot come first, then the task's objects.
TABLE_ID, ROBOT_ID = 0, 1
#: Compiled models kept for reuse (one per task x condition geometry).
MODEL_CACHE_SIZE = 24


@dataclass
class CompiledScene:
    """A compiled model with the indices the driver needs (shared by every seed of one task x condition)."""

    model: mujoco.MjModel
    arm_qpos: np.ndarray
    arm_dofs: np.ndarray
    finger_qpos: np.ndarray
    object_bodies: dict[str, int]
    object_qpos: dict[str, int]
    object_dofs: dict[str, int]
    geom_object_ids: np.ndarray
    geom_object_names: dict[int, str]
    pad_geoms: np.ndarray
    labels: dict[int, str]
    tcp_site: int


def compile_scene(spec: SceneSpec, config: SimPiperConfig) -> CompiledScene:
    """Build and compile the MJCF of `spec`'s geometry (positions are set per episode by the driver)."""
    size = (
        max(config.image_width, config.wrist_image_width, 64),
        max(config.image_height, config.wrist_image_height, 64),
    )
    xml = build_scene_xml(
        scene_objects_mjcf(spec),
        table_rgba=spec.table_rgba,
        front_camera=FrontCameraPlacement(fovy_deg=config.front_fovy_deg),
        wrist_fovy_deg=config.wrist_fovy_deg,
        timestep_s=config.physics_timestep_s,
        offscreen_size=size,
    )
    model = mujoco.MjModel.from_xml_string(xml)

    def jid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    labels = {TABLE_ID: "table", ROBOT_ID: "robot"}
    body_to_object = np.full(model.nbody, -1, dtype=np.int32)
    for name in ARM_BODY_NAMES:
        body_to_object[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)] = ROBOT_ID
    object_bodies, object_qpos, object_dofs = {}, {}, {}
    for k, obj in enumerate(spec.objects):
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, obj.body)
        object_bodies[obj.name] = body
        body_to_object[body] = k + 2
        labels[k + 2] = obj.name
        if obj.free:
            j = jid(f"{obj.body}_joint")
            object_qpos[obj.name] = int(model.jnt_qposadr[j])
            object_dofs[obj.name] = int(model.jnt_dofadr[j])
    geom_object_ids = body_to_object[model.geom_bodyid].astype(np.int32)
    for name in ("table", "table_body"):
        geom_object_ids[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)] = TABLE_ID
    geom_object_names = {g: labels[int(i)] for g, i in enumerate(geom_object_ids) if int(i) >= 2}
    return CompiledScene(
        model=model,
        arm_qpos=np.array([model.jnt_qposadr[jid(n)] for n in ARM_JOINT_NAMES]),
        arm_dofs=np.array([model.jnt_dofadr[jid(n)] for n in ARM_JOINT_NAMES]),
        finger_qpos=np.array([model.jnt_qposadr[jid(n)] for n in FINGER_JOINT_NAMES]),
        object_bodies=object_bodies,
        object_qpos=object_qpos,
        object_dofs=object_dofs,
        geom_object_ids=geom_object_ids,
        geom_object_names=geom_object_names,
        pad_geoms=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in FINGER_PAD_GEOMS]),
        labels=labels,
        tcp_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE),
    )


class SimPiper:
    """The Piper arm in a MuJoCo tabletop scene, behind the `RobotDriver` interface.

    `reset(EpisodeSpec(task, condition, seed))` builds the scene (cached per task x condition), places the
    objects for the seed, homes the arm and lets the objects settle. Each `wait_for_next_tick()` steps the
    physics 1 / control_rate_hz seconds; images are rendered only when an observation is asked for. The
    verdict (`outcome()`) is the task's success predicate on the simulator's state, confirmed after a short
    settling simulation on a scratch copy.

    Observations carry privileged extras a scripted expert may read (never the tree): `object_poses` (name ->
    (7,) position + quaternion w, x, y, z), `tick`, `control_rate_hz`, `scene` (the SceneSpec), `tcp_position_m`,
    `max_ticks`.

    Args:
        config: the driver's parameters.
    """

    def __init__(self, config: SimPiperConfig | None = None) -> None:
        self.config = config or SimPiperConfig()
        self.control_rate_hz = float(self.config.control_rate_hz)
        self.joint_limits_rad = PIPER_JOINT_LIMITS_RAD.copy()
        self.max_joint_step_rad = float(self.config.max_joint_step_rad)
        self._cache: OrderedDict[tuple, CompiledScene] = OrderedDict()
        self._scene: CompiledScene | None = None
        self._data: mujoco.MjData | None = None
        self._scratch: mujoco.MjData | None = None
        self._rig: CameraRig | None = None
        self._rig_model: mujoco.MjModel | None = None
        self._spec: SceneSpec | None = None
        self._instruction = ""
        self._tick = 0
        self._outcome_cache: tuple[int, EpisodeOutcome] | None = None
        self._connected = False

    # -- RobotDriver -----------------------------------------------------------------------------------------

    def connect(self) -> None:
        self._connected = True

    def reset(self, episode: EpisodeSpec) -> Observation:
        self._connected = True
        spec = build_scene_spec(
            episode.task,
            episode.condition,
            episode.seed,
            jitter_m=self.config.reset_jitter_m,
            yaw_jitter_rad=self.config.reset_yaw_jitter_rad,
            layout_shift_m=episode.layout_shift_m,
        )
        scene = self._compiled(spec)
        if self._scene is not scene or self._data is None:
            self._scene = scene
            self._data = mujoco.MjData(scene.model)
            self._scratch = mujoco.MjData(scene.model)
        model, data = scene.model, self._data
        mujoco.mj_resetData(model, data)
        for obj in spec.objects:
            body = scene.object_bodies[obj.name]
            quat = np.array([np.cos(obj.yaw_rad / 2), 0.0, 0.0, np.sin(obj.yaw_rad / 2)])
            if obj.free:
                adr = scene.object_qpos[obj.name]
                data.qpos[adr : adr + 3] = obj.position_m
                data.qpos[adr + 3 : adr + 7] = quat
            else:
                # Fixed bodies share the cached model; every reset rewrites all of them, so seeds stay independent.
                model.body_pos[body] = obj.position_m
                model.body_quat[body] = quat
        data.qpos[scene.arm_qpos] = PIPER_HOME_RAD
        data.qpos[scene.finger_qpos] = GRIPPER_MAX_OPENING_M / 2
        data.ctrl[:6] = PIPER_HOME_RAD
        data.ctrl[6] = GRIPPER_MAX_OPENING_M
        mujoco.mj_forward(model, data)
        settle_steps = round(self.config.settle_s / model.opt.timestep)
        if settle_steps:
            mujoco.mj_step(model, data, nstep=settle_steps)
        data.time = 0.0
        self._spec = spec
        self._instruction = episode.instruction or spec.instruction
        self._tick = 0
        self._outcome_cache = None
        return self.get_observation()

    def get_observation(self) -> Observation:
        scene, data = self._require()
        mujoco.mj_forward(scene.model, data)
        cameras = self._camera_rig().render(data) if self._rig_setups() else {}
        return Observation(
            time_s=self._tick / self.control_rate_hz,
            joint_positions_rad=data.qpos[scene.arm_qpos].copy(),
            gripper_opening_m=float(data.qpos[scene.finger_qpos].sum()),
            cameras=cameras,
            instruction=self._instruction,
            extras={
                "object_poses": self.object_poses(),
                "tick": self._tick,
                "control_rate_hz": self.control_rate_hz,
                "scene": self._spec,
                "tcp_position_m": data.site_xpos[scene.tcp_site].copy(),
                "max_ticks": self.max_ticks,
            },
        )

    def send_action(self, joint_targets_rad: FloatArray, gripper_opening_m: float) -> None:
        scene, data = self._require()
        targets = np.asarray(joint_targets_rad, dtype=float).reshape(-1)
        if targets.shape != (6,) or not np.all(np.isfinite(targets)) or not np.isfinite(gripper_opening_m):
            raise ValueError(
                f"send_action needs 6 finite joint targets (rad) and a finite gripper opening (m); got "
                f"{targets.tolist()} and {gripper_opening_m!r}"
            )
        data.ctrl[:6] = np.clip(targets, self.joint_limits_rad[:, 0], self.joint_limits_rad[:, 1])
        data.ctrl[6] = float(np.clip(gripper_opening_m, 0.0, GRIPPER_MAX_OPENING_M))

    def wait_for_next_tick(self) -> None:
        scene, data = self._require()
        mujoco.mj_step(scene.model, data, nstep=self.config.substeps)
        self._tick += 1

    def outcome(self) -> EpisodeOutcome | None:
        if self._spec is None or self._data is None:
            return None
        if self._outcome_cache is not None and self._outcome_cache[0] == self._tick:
            return self._outcome_cache[1]
        verdict = judge(self._spec, self.scene_state())
        if verdict.success and self.config.settle_s > 0.0:
            verdict = self._settled_verdict(verdict)
        self._outcome_cache = (self._tick, verdict)
        return verdict

    def stop(self) -> None:
        try:
            if self._scene is not None and self._data is not None:
                self._data.ctrl[:6] = self._data.qpos[self._scene.arm_qpos]
        except Exception:
            pass

    def disconnect(self) -> None:
        try:
            if self._rig is not None:
                self._rig.close()
        except Exception:
            pass
        self._rig = None
        self._rig_model = None
        self._connected = False

    # -- state the tests, the expert and the tools read ------------------------------------------------------

    @property
    def scene_spec(self) -> SceneSpec:
        if self._spec is None:
            raise RuntimeError("no episode yet: call reset(EpisodeSpec(task, condition, seed)) first")
        return self._spec

    @property
    def model(self) -> mujoco.MjModel:
        return self._require()[0].model

    @property
    def data(self) -> mujoco.MjData:
        return self._require()[1]

    @property
    def tick(self) -> int:
        return self._tick

    @property
    def max_ticks(self) -> int:
        """The episode length for the current task, scaled to the control rate."""
        return round(self.scene_spec.max_ticks * self.control_rate_hz / 10.0)

    def object_poses(self) -> dict[str, FloatArray]:
        """Object name -> (7,) position (m) and quaternion (w, x, y, z) in the base frame."""
        scene, data = self._require()
        return {
            name: np.concatenate([data.xpos[body], data.xquat[body]])
            for name, body in scene.object_bodies.items()
        }

    def scene_state(self, data: mujoco.MjData | None = None) -> SceneState:
        """What the success predicates read, from `data` (default: the live simulation)."""
        scene, live = self._require()
        data = live if data is None else data
        poses = {
            name: np.concatenate([data.xpos[b], data.xquat[b]]) for name, b in scene.object_bodies.items()
        }
        speeds = {
            name: float(np.linalg.norm(data.qvel[adr : adr + 3])) for name, adr in scene.object_dofs.items()
        }
        touching = set()
        n = data.ncon
        if n:
            g1 = data.contact.geom1[:n]
            g2 = data.contact.geom2[:n]
            pads = scene.pad_geoms
            for a, b in zip(g1.tolist(), g2.tolist(), strict=True):
                if a in pads and b in scene.geom_object_names:
                    touching.add(scene.geom_object_names[b])
                elif b in pads and a in scene.geom_object_names:
                    touching.add(scene.geom_object_names[a])
        return SceneState(poses=poses, speeds_m_s=speeds, touching_gripper=frozenset(touching))

    def set_object_pose(self, name: str, position_m: FloatArray, quat_wxyz: FloatArray | None = None) -> None:
        """Teleport a movable object (tests and tools), then recompute the derived state."""
        scene, data = self._require()
        if name not in scene.object_qpos:
            raise KeyError(f"'{name}' is not a movable object; movable: {sorted(scene.object_qpos)}")
        adr = scene.object_qpos[name]
        data.qpos[adr : adr + 3] = position_m
        if quat_wxyz is not None:
            data.qpos[adr + 3 : adr + 7] = quat_wxyz
        dof = scene.object_dofs[name]
        data.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(scene.model, data)
        self._outcome_cache = None

    # -- internals -------------------------------------------------------------------------------------------

    def _require(self) -> tuple[CompiledScene, mujoco.MjData]:
        if self._scene is None or self._data is None:
            raise RuntimeError("the simulated Piper has no episode yet: call reset(EpisodeSpec(...)) first")
        return self._scene, self._data

    def _compiled(self, spec: SceneSpec) -> CompiledScene:
        key = geometry_key(spec)
        scene = self._cache.get(key)
        if scene is None:
            scene = compile_scene(spec, self.config)
            self._cache[key] = scene
            while len(self._cache) > MODEL_CACHE_SIZE:
                self._cache.popitem(last=False)
        self._cache.move_to_end(key)
        return scene

    def _rig_setups(self) -> list[CameraSetup]:
        c = self.config
        setups = []
        if c.render_front:
            setups.append(
                CameraSetup(FRONT_CAMERA, c.image_width, c.image_height, c.front_depth, c.front_segmentation)
            )
        if c.render_wrist:
            setups.append(
                CameraSetup(
                    WRIST_CAMERA,
                    c.wrist_image_width,
                    c.wrist_image_height,
                    c.wrist_depth,
                    c.wrist_segmentation,
                )
            )
        return setups

    def _camera_rig(self) -> CameraRig:
        scene, _ = self._require()
        if self._rig is None or self._rig_model is not scene.model:
            if self._rig is not None:
                self._rig.close()
            self._rig = CameraRig(
                scene.model,
                self._rig_setups(),
                scene.geom_object_ids,
                scene.labels,
                shadows=self.config.shadows,
            )
            self._rig_model = scene.model
        return self._rig

    def _settled_verdict(self, verdict: EpisodeOutcome) -> EpisodeOutcome:
        """Re-judge after `settle_s` more simulated seconds on a scratch copy ("resting stably")."""
        scene, data = self._require()
        scratch = self._scratch
        assert scratch is not None
        mujoco.mj_copyData(scratch, scene.model, data)
        mujoco.mj_step(
            scene.model, scratch, nstep=max(1, round(self.config.settle_s / scene.model.opt.timestep))
        )
        mujoco.mj_forward(scene.model, scratch)
        settled = judge(self.scene_spec, self.scene_state(scratch))
        if settled.success:
            return verdict
        return EpisodeOutcome(False, f"not stable: after {self.config.settle_s:g} s {settled.reason}")
