"""Builds the simulated Piper's MJCF in code from `piper_description`, the one source of truth for its kinematics."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from afi_bt.kinematics.piper_description import (
    FLANGE_TO_TCP_M,
    GRIPPER_MAX_OPENING_M,
    PIPER_DH,
    PIPER_JOINT_LIMITS_RAD,
    ModifiedDHLink,
)
from afi_bt.types import FloatArray

#: Names the driver, the cameras and the tests look up in the compiled model (the URDF uses the same joints).
ARM_JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
FINGER_JOINT_NAMES = ("finger_left_joint", "finger_right_joint")
ARM_BODY_NAMES = (
    "base_link",
    "link1",
    "link2",
    "link3",
    "link4",
    "link5",
    "link6",
    "finger_left",
    "finger_right",
)
FINGER_PAD_GEOMS = ("finger_left_pad", "finger_right_pad")
TCP_SITE = "tcp"
GRIPPER_ACTUATOR = "gripper"
WRIST_CAMERA = "wrist"
FRONT_CAMERA = "front"

#: Position-servo gains per joint (Menagerie's Piper: kp 80/80/80/40/10/10, kv 5/5/5/5/1.5/1.5).
ARM_KP = (80.0, 80.0, 80.0, 40.0, 10.0, 10.0)
ARM_KV = (5.0, 5.0, 5.0, 5.0, 1.5, 1.5)
#: Rotor inertia reflected through the gearboxes (kg m^2); it dominates the light links and keeps the stiff
#: servos stable at a 2 ms step.
ARM_ARMATURE = (0.1, 0.1, 0.1, 0.02, 0.02, 0.02)
#: The gripper servo acts on the total opening (a tendon over both fingers). Menagerie's kp 40 squeezes a
#: 3 cm object with about 1 N, too little to lift a 0.15 kg lid by friction; 300 N/m (capped at 12 N per
#: finger) squeezes like the real gripper's lower effort settings.
GRIPPER_KP = 300.0
GRIPPER_KV = 8.0
GRIPPER_FORCE_LIMIT_N = 12.0

#: Link masses (kg) and capsule radii (m), rough figures of the Piper's housings (vendor URDF inertials
#: rounded); only the servo dynamics and the contact envelope depend on them (gravity is compensated).
LINK_MASS_KG = (0.15, 0.30, 0.30, 0.13, 0.15, 0.35)
LINK_RADIUS_M = (0.045, 0.035, 0.03, 0.03, 0.028, 0.03)
FINGER_MASS_KG = 0.03

#: Gripper geometry in the flange frame (z along the approach). Fingers slide along the flange x axis, as in
#: the project's URDF. Each pad is a box whose inner face sits at +-opening/2, centred so that the tool-centre
#: point (FLANGE_TO_TCP_M) is 1 cm short of the finger tips.
PAD_HALF_LENGTH_M = 0.025
PAD_HALF_THICKNESS_M = 0.005
PAD_HALF_WIDTH_M = 0.01
PAD_CENTRE_Z_M = FLANGE_TO_TCP_M + 0.01 - PAD_HALF_LENGTH_M
HOUSING_HALF_SIZE_M = (0.05, 0.03, 0.045)
HOUSING_CENTRE_Z_M = PAD_CENTRE_Z_M - PAD_HALF_LENGTH_M - HOUSING_HALF_SIZE_M[2] + 0.005

#: The wrist camera's tilt from the approach axis toward the fingers.
WRIST_CAMERA_TILT_DEG = 30.0

#: Contact bits: the arm's geoms (2) touch the world (1) but not each other, so link-link contacts never arise.
ARM_CONTYPE, ARM_CONAFFINITY = 2, 1
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3


def rot_x(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_from_matrix(rotation: FloatArray) -> FloatArray:
    """MuJoCo quaternion (w, x, y, z) of a 3x3 rotation (Shepperd's method, w >= 0)."""
    r = np.asarray(rotation, dtype=float)
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    else:
        i = int(np.argmax([r[0, 0], r[1, 1], r[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1e-12, 1.0 + r[i, i] - r[j, j] - r[k, k]))
        q = np.zeros(4)
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def matrix_from_quat(quat: FloatArray) -> FloatArray:
    """3x3 rotation of a MuJoCo quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def look_at_xyaxes(eye_m: FloatArray, target_m: FloatArray) -> FloatArray:
    """MuJoCo camera `xyaxes` (x right, y up; the camera looks along -z) for a camera at `eye_m` facing `target_m`."""
    forward = np.asarray(target_m, float) - np.asarray(eye_m, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.concatenate([right, up])


def fmt(values: FloatArray | tuple[float, ...] | list[float]) -> str:
    """Numbers for an MJCF attribute, with no -0 or 1e-17 noise from cos(pi/2)."""
    return " ".join(repr(0.0 if abs(float(v)) < 1e-12 else round(float(v), 10)) for v in values)


def dh_body_frame(link: ModifiedDHLink) -> tuple[FloatArray, FloatArray]:
    """Position and quaternion of DH frame i in frame i-1 at q = 0, the rotation RotZ(q) being the hinge.

    RotX(alpha) TransX(a) RotZ(q + offset) TransZ(d) = [RotX(alpha) TransX(a) TransZ'(d) RotZ(offset)] RotZ(q):
    RotZ commutes with TransZ, so the fixed part is a body offset and the joint a hinge about the body's z.
    """
    pos = np.array([link.a_m, 0.0, 0.0]) + rot_x(link.alpha_rad) @ np.array([0.0, 0.0, link.d_m])
    rotation = rot_x(link.alpha_rad) @ rot_z(link.theta_offset_rad)
    return pos, quat_from_matrix(rotation)


def _link_capsule(index: int) -> str:
    """A capsule along link i from its joint to the next joint (via the DH corner), for contacts and looks."""
    radius = LINK_RADIUS_M[index]
    cls = f'contype="{ARM_CONTYPE}" conaffinity="{ARM_CONAFFINITY}"'
    if index + 1 < len(PIPER_DH):
        end, _ = dh_body_frame(PIPER_DH[index + 1])
    else:
        end = np.array([0.0, 0.0, HOUSING_CENTRE_Z_M - HOUSING_HALF_SIZE_M[2]])
    if np.linalg.norm(end) < 1e-6:
        # Zero-length links (the wrist's) still get a short housing along their joint axis.
        end = np.array([0.0, 0.0, radius])
        start = -end
    else:
        start = np.zeros(3)
    colour = "0.15 0.15 0.17 1" if index % 2 else "0.82 0.82 0.84 1"
    return (
        f'<geom name="link{index + 1}_geom" type="capsule" fromto="{fmt(np.concatenate([start, end]))}" '
        f'size="{radius}" rgba="{colour}" {cls}/>'
    )


@dataclass(frozen=True)
class ArmMJCF:
    """The arm's MJCF pieces, to be placed into one `<mujoco>` document.

    Attributes:
        worldbody: the `base_link` body tree (links, gripper, wrist camera, TCP site).
        actuator: the seven position servos (six joints, one gripper opening).
        tendon: the gripper-opening tendon (sum of both finger slides).
        equality: the mirror constraint between the fingers.
    """

    worldbody: str
    actuator: str
    tendon: str
    equality: str


def build_arm_mjcf(wrist_fovy_deg: float = 70.0) -> ArmMJCF:
    """The Piper arm as MJCF, from the modified-DH table, joint limits and gripper facts of `piper_description`.

    Link i's body frame is DH frame i, so the `tcp` site sits exactly where `dh_tcp_position` puts it.

    Args:
        wrist_fovy_deg: vertical field of view of the wrist camera.
    """
    arm = f'contype="{ARM_CONTYPE}" conaffinity="{ARM_CONAFFINITY}"'
    lines = [
        '<body name="base_link" pos="0 0 0">',
        f'  <geom name="base_geom" type="cylinder" pos="0 0 0.04" size="0.055 0.04" rgba="0.82 0.82 0.84 1" {arm}/>',
    ]
    closing = []
    for i, (link, name) in enumerate(zip(PIPER_DH, ARM_JOINT_NAMES, strict=True)):
        pos, quat = dh_body_frame(link)
        lower, upper = PIPER_JOINT_LIMITS_RAD[i]
        indent = "  " * (i + 1)
        mass = LINK_MASS_KG[i]
        inertia = 0.4 * mass * LINK_RADIUS_M[i] ** 2 + 1e-4
        lines += [
            f'{indent}<body name="link{i + 1}" pos="{fmt(pos)}" quat="{fmt(quat)}" gravcomp="1">',
            f'{indent}  <inertial pos="0 0 0" mass="{mass}" diaginertia="{inertia} {inertia} {inertia}"/>',
            f'{indent}  <joint name="{name}" type="hinge" axis="0 0 1" range="{lower} {upper}" '
            f'armature="{ARM_ARMATURE[i]}" damping="0.05" frictionloss="0.01"/>',
            f"{indent}  {_link_capsule(i)}",
        ]
        closing.append(f"{indent}</body>")
    indent = "  " * (len(PIPER_DH) + 1)
    hx, hy, hz = HOUSING_HALF_SIZE_M
    half_stroke = GRIPPER_MAX_OPENING_M / 2
    lines += [
        f'{indent}<geom name="gripper_housing" type="box" pos="0 0 {HOUSING_CENTRE_Z_M}" size="{hx} {hy} {hz}" '
        f'rgba="0.2 0.2 0.22 1" {arm}/>',
        f'{indent}<site name="{TCP_SITE}" pos="0 0 {FLANGE_TO_TCP_M}" size="0.004" rgba="1 0 0 0.5" group="4"/>',
    ]
    # The wrist camera sits on top of the housing (the -x side, away from the fingers' travel), tilted toward
    # the fingers so that their tips show at the bottom of the image. MuJoCo cameras look along their -z
    # with y up: columns x = -y_flange, y = -x_flange tilted, z = minus the viewing direction.
    tilt = math.radians(WRIST_CAMERA_TILT_DEG)
    view = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    up = np.array([-math.cos(tilt), 0.0, math.sin(tilt)])
    cam_rot = np.column_stack([np.cross(up, -view), up, -view])
    lines.append(
        f'{indent}<camera name="{WRIST_CAMERA}" pos="{fmt([-hx - 0.025, 0.0, HOUSING_CENTRE_Z_M + hz])}" '
        f'quat="{fmt(quat_from_matrix(cam_rot))}" fovy="{wrist_fovy_deg}"/>'
    )
    pad = f'friction="1.5 0.02 0.0001" condim="4" solref="0.004 1" solimp="0.95 0.99 0.001" {arm}'
    for side, sign in (("left", 1.0), ("right", -1.0)):
        joint = f"finger_{side}_joint"
        lines += [
            f'{indent}<body name="finger_{side}" pos="0 0 0" gravcomp="1">',
            f'{indent}  <inertial pos="0 0 {PAD_CENTRE_Z_M}" mass="{FINGER_MASS_KG}" diaginertia="1e-5 1e-5 1e-5"/>',
            f'{indent}  <joint name="{joint}" type="slide" axis="{fmt([sign, 0.0, 0.0])}" range="0 {half_stroke}" '
            f'armature="0.01" damping="0.5"/>',
            f'{indent}  <geom name="finger_{side}_pad" type="box" '
            f'pos="{fmt([sign * PAD_HALF_THICKNESS_M, 0.0, PAD_CENTRE_Z_M])}" '
            f'size="{PAD_HALF_THICKNESS_M} {PAD_HALF_WIDTH_M} {PAD_HALF_LENGTH_M}" rgba="0.1 0.1 0.1 1" {pad}/>',
            f"{indent}</body>",
        ]
    lines += list(reversed(closing))
    lines.append("</body>")

    actuator = []
    for i, name in enumerate(ARM_JOINT_NAMES):
        lower, upper = PIPER_JOINT_LIMITS_RAD[i]
        actuator.append(
            f'<position name="{name}" joint="{name}" kp="{ARM_KP[i]}" kv="{ARM_KV[i]}" '
            f'ctrlrange="{lower} {upper}" ctrllimited="true"/>'
        )
    actuator.append(
        f'<position name="{GRIPPER_ACTUATOR}" tendon="gripper_opening" kp="{GRIPPER_KP}" kv="{GRIPPER_KV}" '
        f'ctrlrange="0 {GRIPPER_MAX_OPENING_M}" ctrllimited="true" '
        f'forcerange="{-GRIPPER_FORCE_LIMIT_N} {GRIPPER_FORCE_LIMIT_N}" forcelimited="true"/>'
    )
    tendon = (
        '<fixed name="gripper_opening">'
        f'<joint joint="{FINGER_JOINT_NAMES[0]}" coef="1"/><joint joint="{FINGER_JOINT_NAMES[1]}" coef="1"/>'
        "</fixed>"
    )
    equality = (
        f'<joint joint1="{FINGER_JOINT_NAMES[1]}" joint2="{FINGER_JOINT_NAMES[0]}" polycoef="0 1 0 0 0" '
        'solref="0.005 1"/>'
    )
    return ArmMJCF(
        worldbody="\n".join(lines),
        actuator="\n".join(actuator),
        tendon=tendon,
        equality=equality,
    )


@dataclass(frozen=True)
class FrontCameraPlacement:
    """Where the front camera stands and what it looks at (base frame, m).

    Attributes:
        eye_m: camera position.
        target_m: the point at the image centre.
        fovy_deg: vertical field of view.
    """

    eye_m: tuple[float, float, float] = (0.64, 0.0, 0.36)
    target_m: tuple[float, float, float] = (0.24, 0.0, 0.03)
    fovy_deg: float = 58.0


def build_scene_xml(
    objects_worldbody: str,
    objects_assets: str = "",
    table_rgba: tuple[float, float, float, float] = (0.92, 0.92, 0.9, 1.0),
    front_camera: FrontCameraPlacement | None = None,
    wrist_fovy_deg: float = 70.0,
    timestep_s: float = 0.002,
    offscreen_size: tuple[int, int] = (640, 480),
) -> str:
    """One MJCF document: options, the table, lights, the front camera, the arm, and the task's objects.

    Args:
        objects_worldbody: bodies of the task's objects (tasks.py builds them).
        objects_assets: materials or textures those bodies use.
        table_rgba: the table top's colour (white in distribution, black under the background shift).
        front_camera: the front camera's placement (None: the default placement).
        wrist_fovy_deg: the wrist camera's vertical field of view.
        timestep_s: physics step.
        offscreen_size: (width, height) of the offscreen buffer, at least the largest rendered image.
    """
    cam = front_camera or FrontCameraPlacement()
    arm = build_arm_mjcf(wrist_fovy_deg)
    xyaxes = look_at_xyaxes(np.array(cam.eye_m), np.array(cam.target_m))
    width, height = offscreen_size
    world = f'contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}"'
    return f"""<mujoco model="afi_sim_piper">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep_s}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <!-- No multisampling: it would blend the segmentation pass's id colours at object edges (and costs time in
         software rendering); coarse tessellation, since images are small. -->
    <quality shadowsize="0" offsamples="0" numslices="16" numstacks="8" numquads="1"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
  </visual>
  <asset>
    {objects_assets}
  </asset>
  <worldbody>
    <light name="top" directional="true" pos="0.3 0 1.5" dir="0 0 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <!-- The table top is a plane (plane contacts are analytic and cheap; boxes on a box table were most of the
         physics time); the box below only gives it visible edges. -->
    <geom name="table" type="plane" pos="0.3 0 0" size="0.8 0.9 0.05" rgba="{fmt(table_rgba)}"
          friction="0.8 0.005 0.0001" {world}/>
    <geom name="table_body" type="box" pos="0.3 0 -0.021" size="0.8 0.9 0.02" rgba="{fmt(table_rgba)}"
          contype="0" conaffinity="0"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.1" rgba="0.35 0.33 0.3 1" contype="0" conaffinity="0"/>
    <camera name="{FRONT_CAMERA}" pos="{fmt(cam.eye_m)}" xyaxes="{fmt(xyaxes)}" fovy="{cam.fovy_deg}"/>
    {arm.worldbody}
    {objects_worldbody}
  </worldbody>
  <tendon>{arm.tendon}</tendon>
  <equality>{arm.equality}</equality>
  <actuator>
    {arm.actuator}
  </actuator>
</mujoco>
"""
