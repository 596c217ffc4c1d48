"""Renders the simulated cameras into CameraFrames: RGB, metric depth, per-pixel object ids, K and pose."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

# Headless rendering needs the EGL backend chosen before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

import importlib  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from afi_bt.types import CameraFrame, FloatArray  # noqa: E402

#: MUJOCO_GL value -> module with that backend's GLContext.
_GL_BACKENDS = {"egl": "mujoco.egl", "osmesa": "mujoco.osmesa", "glfw": "mujoco.glfw"}


def _gl_context_class() -> Any:
    """The GLContext class MUJOCO_GL asks for (default EGL), whatever imported mujoco first.

    `mujoco.gl_context` fixes its backend when mujoco is first imported; a test or tool that imports mujoco
    before this module would otherwise get GLFW, which needs a display.
    """
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    if backend not in _GL_BACKENDS:
        raise ValueError(
            f"MUJOCO_GL={backend!r} is not one of {sorted(_GL_BACKENDS)}; use egl for headless rendering"
        )
    return importlib.import_module(_GL_BACKENDS[backend]).GLContext


#: MuJoCo cameras look along their -z with y up; OpenCV cameras look along +z with y down.
MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraSetup:
    """One camera to render.

    Attributes:
        name: the MJCF camera's name ("front", "wrist").
        width: image width in pixels.
        height: image height in pixels.
        depth: render metric depth along the optical axis.
        segmentation: render per-pixel object ids.
    """

    name: str
    width: int
    height: int
    depth: bool = True
    segmentation: bool = True


def intrinsics_from_fovy(fovy_deg: float, width: int, height: int) -> FloatArray:
    """The pinhole matrix K of an OpenGL camera with vertical field of view `fovy_deg` (square pixels).

    OpenGL puts pixel column i's centre at NDC (2 (i + 0.5) / W - 1), so with OpenCV's convention (pixel centres
    at integer coordinates) the principal point is ((W - 1) / 2, (H - 1) / 2).
    """
    f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def camera_to_base(data: mujoco.MjData, camera_id: int) -> FloatArray:
    """The camera's pose in the world (= robot base) frame with OpenCV axes (x right, y down, z forward)."""
    pose = np.eye(4)
    pose[:3, :3] = data.cam_xmat[camera_id].reshape(3, 3) @ MUJOCO_TO_OPENCV
    pose[:3, 3] = data.cam_xpos[camera_id]
    return pose


class CameraRig:
    """Offscreen renderer for a set of cameras of one model, sharing one GL context and one scene.

    Per frame it renders at most two passes per camera: the colour image, and (when depth or segmentation is
    wanted) one pass in MuJoCo's segmentation mode whose colour buffer encodes geom ids and whose depth buffer
    gives the depth (segmentation mode makes depth more accurate: no blending).

    Args:
        model: the compiled model (its offscreen buffer must be at least as large as every camera).
        cameras: what to render.
        geom_object_ids: (ngeom,) int32 object id per model geom (-1: not an object).
        object_labels: object id -> name, copied into each frame's `segment_labels`.
        shadows: render shadows (slower).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cameras: list[CameraSetup],
        geom_object_ids: np.ndarray,
        object_labels: dict[int, str],
        shadows: bool = False,
    ) -> None:
        self._model = model
        self._cameras = cameras
        self._geom_object_ids = np.asarray(geom_object_ids, dtype=np.int32)
        self._labels = dict(object_labels)
        self._camera_ids = {}
        for cam in cameras:
            cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam.name)
            if cam_id < 0:
                raise ValueError(
                    f"camera '{cam.name}' is not in the model; cameras there: {self.model_cameras()}"
                )
            if cam.width > model.vis.global_.offwidth or cam.height > model.vis.global_.offheight:
                raise ValueError(
                    f"camera '{cam.name}' is {cam.width}x{cam.height} but the offscreen buffer is "
                    f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}; build the model with a larger "
                    "offscreen_size"
                )
            self._camera_ids[cam.name] = cam_id
        self._intrinsics = {
            cam.name: intrinsics_from_fovy(
                float(model.cam_fovy[self._camera_ids[cam.name]]), cam.width, cam.height
            )
            for cam in cameras
        }
        width = max(c.width for c in cameras) if cameras else 1
        height = max(c.height for c in cameras) if cameras else 1
        self._gl = _gl_context_class()(width, height)
        self._gl.make_current()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._shadows = shadows
        extent = model.stat.extent
        self._znear = float(np.float32(model.vis.map.znear * extent))
        self._zfar = float(np.float32(model.vis.map.zfar * extent))
        self._closed = False

    def model_cameras(self) -> list[str]:
        return [
            mujoco.mj_id2name(self._model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(self._model.ncam)
        ]

    def intrinsics(self, name: str) -> FloatArray:
        return self._intrinsics[name].copy()

    def _metric_depth(self, raw: np.ndarray) -> np.ndarray:
        # MuJoCo's reversed-Z perspective depth buffer back to distance along the optical axis (the same
        # algebra as mujoco.Renderer, in float64 for precision).
        zfar, znear = self._zfar, self._znear
        c_coef = -(zfar + znear) / (zfar - znear)
        d_coef = -(2.0 * zfar * znear) / (zfar - znear)
        c_coef = -0.5 * c_coef - 0.5
        d_coef = -0.5 * d_coef
        depth = d_coef / (raw.astype(np.float64) + c_coef)
        # Nothing drawn there: report invalid (0), as a depth camera would.
        depth[raw <= 0.0] = 0.0
        return depth.astype(np.float32)

    def render(self, data: mujoco.MjData) -> dict[str, CameraFrame]:
        """Render every camera at the current state of `data` (call `mj_forward` or step first)."""
        if self._closed:
            raise RuntimeError("the camera rig was closed; build a new one")
        self._gl.make_current()
        frames = {}
        for cam in self._cameras:
            cam_id = self._camera_ids[cam.name]
            self._camera.fixedcamid = cam_id
            mujoco.mjv_updateScene(
                self._model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
            )
            self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self._shadows
            self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            self._scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
            rect = mujoco.MjrRect(0, 0, cam.width, cam.height)
            rgb = np.empty((cam.height, cam.width, 3), dtype=np.uint8)
            mujoco.mjr_render(rect, self._scene, self._context)
            mujoco.mjr_readPixels(rgb, None, rect, self._context)
            depth = None
            segmentation = None
            if cam.depth or cam.segmentation:
                self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
                self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
                ids_rgb = np.empty((cam.height, cam.width, 3), dtype=np.uint8)
                raw_depth = np.empty((cam.height, cam.width), dtype=np.float32)
                mujoco.mjr_render(rect, self._scene, self._context)
                mujoco.mjr_readPixels(ids_rgb, raw_depth, rect, self._context)
                self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
                self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
                if cam.depth:
                    depth = np.ascontiguousarray(np.flipud(self._metric_depth(raw_depth)))
                if cam.segmentation:
                    segmentation = np.ascontiguousarray(np.flipud(self._segment_ids(ids_rgb)))
            frames[cam.name] = CameraFrame(
                rgb=np.ascontiguousarray(np.flipud(rgb)),
                depth_m=depth,
                intrinsics=self._intrinsics[cam.name].copy(),
                camera_to_base=camera_to_base(data, cam_id),
                segmentation=segmentation,
                segment_labels=dict(self._labels) if cam.segmentation else {},
            )
        return frames

    def _segment_ids(self, ids_rgb: np.ndarray) -> np.ndarray:
        """Object id per pixel from the segmentation pass's colours (scene geom index + 1; 0 = nothing)."""
        segid = ids_rgb[..., 0].astype(np.int32) | (ids_rgb[..., 1].astype(np.int32) << 8)
        segid |= ids_rgb[..., 2].astype(np.int32) << 16
        ngeom = self._scene.ngeom
        lookup = np.full(ngeom + 1, -1, dtype=np.int32)
        geom_type = int(mujoco.mjtObj.mjOBJ_GEOM)
        for i in range(ngeom):
            g = self._scene.geoms[i]
            if g.objtype == geom_type and g.segid >= 0:
                lookup[g.segid + 1] = self._geom_object_ids[g.objid]
        return lookup[np.clip(segid, 0, ngeom)]

    def close(self) -> None:
        """Free the GL resources. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self._gl.make_current()
            self._context.free()
        finally:
            self._gl.free()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
