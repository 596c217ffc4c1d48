"""UpdateSAF: rebuild the spatial affordance field from the front camera at its own rate and on stage changes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from py_trees.common import Status

from afi_bt.behaviours.base import AFIBehaviour
from afi_bt.context import plugin_ref, plugin_refs
from afi_bt.saf.field import build_saf
from afi_bt.saf.grid import VoxelGrid
from afi_bt.saf.scene import SceneGeometry, backproject_depth
from afi_bt.types import Observation, Stage


@dataclass
class UpdateSAFParams:
    """Parameters of UpdateSAF.

    Attributes:
        perception: the perception plugin instance that segments object phrases.
        subfields: subfield plugin instance -> weight in the fused field (w_target, w_obst, ...).
        camera: the calibrated RGB-D camera the scene is reconstructed from.
        rate_hz: how often the field is rebuilt (the paper publishes it at 2 Hz); stage changes rebuild at once.
        resolution: N of the N x N x N voxel grid.
        bounds_min_m: lower corner of the workspace box in the base frame.
        bounds_max_m: upper corner of the workspace box in the base frame.
        smoothing_sigma_vox: Gaussian smoothing of the fused field, in voxels.
        depth_stride: back-project every n-th pixel of the scene (the target mask is always used in full).
        self_phrases: what perception calls the robot itself; those pixels are left out of the scene cloud,
            so the arm is not an obstacle to itself.
    """

    perception: str = plugin_ref("perception", "perception")
    subfields: dict[str, float] = plugin_refs("subfield", lambda: {"target": 1.0, "obstacles": 0.5})
    camera: str = "front"
    rate_hz: float = 2.0
    resolution: int = 64
    bounds_min_m: tuple[float, float, float] = (0.0, -0.45, 0.0)
    bounds_max_m: tuple[float, float, float] = (0.7, 0.45, 0.5)
    smoothing_sigma_vox: float = 2.0
    depth_stride: int = 2
    self_phrases: tuple[str, ...] = ("robot",)

    def __post_init__(self) -> None:
        if self.rate_hz <= 0:
            raise ValueError(f"rate_hz must be positive, got {self.rate_hz}")
        if self.resolution < 4:
            raise ValueError(f"resolution must be at least 4 voxels, got {self.resolution}")
        if any(lo >= hi for lo, hi in zip(self.bounds_min_m, self.bounds_max_m, strict=True)):
            raise ValueError("bounds_min_m must be below bounds_max_m on every axis")
        if not self.subfields:
            raise ValueError("subfields must name at least one subfield instance with its weight")
        if self.depth_stride < 1:
            raise ValueError(f"depth_stride must be at least 1, got {self.depth_stride}")


class UpdateSAF(AFIBehaviour):
    """Segment the stage's target (and avoid phrases), back-project them and rebuild the fused SAF.

    Rebuilds when `1 / rate_hz` has passed since the last build or the stage changed; otherwise keeps the
    field. SUCCESS every tick (the field is advice: an empty target mask keeps the last field and says so);
    FAILURE only without an observation or camera.
    """

    Params = UpdateSAFParams
    READS = {
        "observation": "latest Observation",
        "stage": "the current Stage (its target and avoid phrases)",
        "eef_position_m": "(3,) EEF position (exempted from the obstacle field)",
    }
    WRITES = {
        "saf": "the fused AffordanceField (lower = better)",
        "target_centroid_m": "(3,) centroid of the stage target's points, or None",
        "scene": "the SceneGeometry the field was built from",
    }

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        p: UpdateSAFParams = self.params
        self.grid = VoxelGrid(np.array(p.bounds_min_m), np.array(p.bounds_max_m), p.resolution)
        self.reset_episode()

    def reset_episode(self) -> None:
        self._last_build_s: float | None = None
        self._last_stage: Stage | None = None

    def update(self) -> Status:
        observation: Observation | None = self.read("observation")
        if observation is None:
            self.say("no observation yet")
            return Status.FAILURE
        frame = observation.cameras.get(self.params.camera)
        if frame is None or frame.depth_m is None:
            self.say(f"no depth from camera '{self.params.camera}'; cameras: {sorted(observation.cameras)}")
            return Status.FAILURE
        stage: Stage | None = self.read("stage")
        if stage is None:
            self.say("no current stage: field unchanged")
            return Status.SUCCESS
        stage_changed = stage != self._last_stage
        due = (
            self._last_build_s is None
            or observation.time_s - self._last_build_s >= 1.0 / self.params.rate_hz - 1e-9
        )
        if not (due or stage_changed) and self._last_build_s is not None:
            age_s = observation.time_s - self._last_build_s
            self.say(f"field for '{stage.target}' is fresh ({age_s:.2f} s old)")
            return Status.SUCCESS
        perception = self.context.plugin(self.params.perception, "perception")
        target_mask = perception.segment(frame, stage.target)
        if not np.any(target_mask):
            self._last_build_s = observation.time_s
            self.say(f"no '{stage.target}' in view of '{self.params.camera}': keeping the last field")
            return Status.SUCCESS
        depth = frame.depth_m
        K, pose = frame.intrinsics, frame.camera_to_base
        target_points = backproject_depth(depth, K, pose, mask=target_mask)
        not_self = np.ones(depth.shape, bool)
        for phrase in self.params.self_phrases:
            not_self &= ~perception.segment(frame, phrase)
        scene_points = backproject_depth(depth, K, pose, mask=not_self, stride=self.params.depth_stride)
        avoid = {
            phrase: backproject_depth(depth, K, pose, mask=perception.segment(frame, phrase))
            for phrase in stage.avoid
        }
        scene = SceneGeometry(scene_points, target_points, self.read("eef_position_m"), avoid)
        subfields = [(w, self.context.plugin(i, "subfield")) for i, w in self.params.subfields.items()]
        self.bb.saf = build_saf(scene, self.grid, subfields, self.params.smoothing_sigma_vox)
        self.bb.scene = scene
        centroid = scene.target_centroid_m
        self.bb.target_centroid_m = centroid
        self._last_build_s, self._last_stage = observation.time_s, stage
        if stage_changed:
            self.context.emit(
                self.name, "saf", f"field now attracts to '{stage.target}'", target=stage.target
            )
        c = centroid if centroid is not None else np.full(3, np.nan)
        self.say(
            f"SAF rebuilt for '{stage.target}': {len(target_points)} target points at "
            f"({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m, {len(scene_points)} scene points"
        )
        return Status.SUCCESS
