"""Writes the Piper's URDF from the modified-DH table in `piper_description` (run as a module to regenerate it)."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from afi_bt.kinematics.piper_description import (
    FLANGE_TO_FINGER_BASE_M,
    FLANGE_TO_TCP_M,
    GRIPPER_MAX_OPENING_M,
    PIPER_DH,
    PIPER_JOINT_LIMITS_RAD,
    ModifiedDHLink,
)
from afi_bt.types import FloatArray

#: The URDF shipped as package data; `python -m afi_bt.kinematics.urdf > afi_bt/kinematics/piper.urdf`.
PIPER_URDF_PATH = Path(__file__).with_name("piper.urdf")

BASE_LINK = "base_link"
FLANGE_LINK = "link6"
TCP_LINK = "tcp"
ARM_JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
FINGER_JOINT_NAMES = ("finger_left_joint", "finger_right_joint")

#: The vendor URDF's own figures (effort 100 on every joint); its velocities (0 and 1 rad/s) are placeholders,
#: so we state pi rad/s rather than pretend to know the firmware's per-joint speed limits.
JOINT_EFFORT_NM = 100.0
JOINT_VELOCITY_RAD_S = math.pi
FINGER_EFFORT_N = 10.0
FINGER_VELOCITY_M_S = 0.1

#: Collision envelopes: rough radii of the Piper's link housings (m), an approximation for clearance checks,
#: not measured from the vendor's meshes.
LINK_RADIUS_M = (0.05, 0.045, 0.04, 0.035, 0.035, 0.035)
BASE_RADIUS_M = 0.06
GRIPPER_BODY_SIZE_M = (0.09, 0.05, 0.09)
FINGER_SIZE_M = (0.01, 0.02, 0.05)

_ZERO_EPS = 1e-12


def rot_x(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_from_matrix(rotation: FloatArray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (fixed axes X, Y, Z: R = Rz(yaw) Ry(pitch) Rx(roll)) of a 3x3 rotation."""
    r = np.asarray(rotation, dtype=float)
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if math.hypot(r[0, 0], r[1, 0]) > 1e-9:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:
        # Gimbal lock: only roll - yaw (or roll + yaw) is defined; put it all in roll.
        roll = math.atan2(-r[1, 2], r[1, 1])
        yaw = 0.0
    return roll, pitch, yaw


def matrix_from_rpy(roll: float, pitch: float, yaw: float) -> FloatArray:
    """The inverse of `rpy_from_matrix`: Rz(yaw) Ry(pitch) Rx(roll)."""
    cp, sp = math.cos(pitch), math.sin(pitch)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return rot_z(yaw) @ ry @ rot_x(roll)


def dh_joint_origin(link: ModifiedDHLink) -> tuple[FloatArray, FloatArray]:
    """The URDF joint origin (xyz in m, 3x3 rotation) of one modified-DH row.

    The row's transform is RotX(alpha) TransX(a) RotZ(q + offset) TransZ(d). RotZ(q) commutes with TransZ(d)
    (both act along z), so it can move to the end: T = [RotX(alpha) TransX(a) RotZ(offset) TransZ(d)] RotZ(q),
    which is exactly a URDF joint (fixed origin, then rotation about the child's z). TransX(a) commutes with
    RotX(alpha), so the origin is translation (a, 0, 0) + RotX(alpha) (0, 0, d) = (a, -sin(alpha) d,
    cos(alpha) d) and rotation RotX(alpha) RotZ(offset).
    """
    rotation = rot_x(link.alpha_rad) @ rot_z(link.theta_offset_rad)
    xyz = np.array([link.a_m, 0.0, 0.0]) + rot_x(link.alpha_rad) @ np.array([0.0, 0.0, link.d_m])
    return xyz, rotation


def _num(value: float) -> str:
    """A float for the file: full precision (repr round-trips), and no -0 or 1e-17 noise from cos(pi/2)."""
    value = 0.0 if abs(value) < _ZERO_EPS else float(value)
    return repr(value)


def _vec(values: FloatArray | tuple[float, ...]) -> str:
    return " ".join(_num(float(v)) for v in values)


def _origin(xyz: FloatArray | tuple[float, ...], rpy: FloatArray | tuple[float, ...]) -> str:
    return f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'


def _cylinder_between(start: FloatArray, end: FloatArray, radius_m: float) -> tuple[str, str, float]:
    """A cylinder from `start` to `end` (link frame): (origin element, geometry element, length)."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    direction = axis / length
    # Rotate the cylinder's own z axis onto `direction`: first pitch it over, then yaw about z.
    pitch = math.acos(max(-1.0, min(1.0, float(direction[2]))))
    yaw = math.atan2(float(direction[1]), float(direction[0])) if pitch > 1e-9 else 0.0
    origin = _origin((start + end) / 2, (0.0, pitch, yaw))
    return origin, f'<cylinder radius="{_num(radius_m)}" length="{_num(length)}"/>', length


def _shapes(elements: list[tuple[str, str]], indent: str) -> list[str]:
    """Visual and collision elements for each (origin, geometry) pair."""
    lines = []
    for tag in ("visual", "collision"):
        for origin, geometry in elements:
            lines += [
                f"{indent}<{tag}>",
                f"{indent}  {origin}",
                f"{indent}  <geometry>{geometry}</geometry>",
                f"{indent}</{tag}>",
            ]
    return lines


def _link(name: str, elements: list[tuple[str, str]]) -> list[str]:
    if not elements:
        return [f"  <link name={quoteattr(name)}/>"]
    return [f"  <link name={quoteattr(name)}>", *_shapes(elements, "    "), "  </link>"]


def _segment_shapes(link_index: int) -> list[tuple[str, str]]:
    """Cylinders along link i (frame i) to the next joint's origin, via the DH corner (a, 0, 0)."""
    radius = LINK_RADIUS_M[link_index]
    elements = []
    if link_index + 1 < len(PIPER_DH):
        nxt = PIPER_DH[link_index + 1]
        corner = np.array([nxt.a_m, 0.0, 0.0])
        end, _ = dh_joint_origin(nxt)
        points = [np.zeros(3), corner, end]
    else:
        points = [np.zeros(3), np.array([0.0, 0.0, FLANGE_TO_FINGER_BASE_M - GRIPPER_BODY_SIZE_M[2]])]
    for start, stop in zip(points[:-1], points[1:], strict=True):
        if np.linalg.norm(stop - start) > 1e-6:
            origin, geometry, _ = _cylinder_between(start, stop, radius)
            elements.append((origin, geometry))
    # A short housing along the joint axis, so that zero-length links (2, 5) still have a collision body.
    housing_m = 2 * radius
    origin = _origin((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    elements.append((origin, f'<cylinder radius="{_num(radius)}" length="{_num(housing_m)}"/>'))
    return elements


def piper_urdf(tcp: bool = True) -> str:
    """The Piper's URDF, derived from `PIPER_DH` and `PIPER_JOINT_LIMITS_RAD`.

    Link i's frame is the modified-DH frame i, so `link6` is the flange of the DH check value. Joints
    `joint1`..`joint6` are revolute about z with the vendor SDK's limits. Two prismatic fingers
    (`finger_left_joint`, `finger_right_joint`, 0 .. GRIPPER_MAX_OPENING_M / 2 each, the right one mimicking
    the left) slide along the flange x axis at FLANGE_TO_FINGER_BASE_M, as the vendor URDF places them.
    Collision shapes are cylinders and boxes (no meshes); no inertials (the file is for kinematics and
    clearance, the MuJoCo model carries its own masses).

    Args:
        tcp: add the fixed `tcp` link FLANGE_TO_TCP_M along the flange z axis (the grasp point FK reports).
    """
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by `python -m afi_bt.kinematics.urdf` from afi_bt/kinematics/piper_description.py;",
        "     do not edit by hand. Frames are the modified-DH frames of firmware S-V1.6-3 and later. -->",
        '<robot name="piper">',
    ]
    base_top = np.array([0.0, 0.0, PIPER_DH[0].d_m - LINK_RADIUS_M[0]])
    origin, geometry, _ = _cylinder_between(np.zeros(3), base_top, BASE_RADIUS_M)
    lines += _link(BASE_LINK, [(origin, geometry)])

    parent = BASE_LINK
    for i, (row, name) in enumerate(zip(PIPER_DH, ARM_JOINT_NAMES, strict=True)):
        child = f"link{i + 1}"
        xyz, rotation = dh_joint_origin(row)
        lower, upper = (float(v) for v in PIPER_JOINT_LIMITS_RAD[i])
        lines += _link(child, _segment_shapes(i))
        lines += [
            f'  <joint name="{name}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f"    {_origin(xyz, rpy_from_matrix(rotation))}",
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_num(lower)}" upper="{_num(upper)}" effort="{_num(JOINT_EFFORT_NM)}" '
            f'velocity="{_num(JOINT_VELOCITY_RAD_S)}"/>',
            "  </joint>",
        ]
        parent = child

    body_z = FLANGE_TO_FINGER_BASE_M - GRIPPER_BODY_SIZE_M[2] / 2
    body = (_origin((0.0, 0.0, body_z), (0.0, 0.0, 0.0)), f'<box size="{_vec(GRIPPER_BODY_SIZE_M)}"/>')
    lines += _link("gripper_base", [body])
    lines += [
        '  <joint name="gripper_base_joint" type="fixed">',
        f'    <parent link="{FLANGE_LINK}"/>',
        '    <child link="gripper_base"/>',
        f"    {_origin((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))}",
        "  </joint>",
    ]
    finger_stroke_m = GRIPPER_MAX_OPENING_M / 2
    for name, sign in zip(FINGER_JOINT_NAMES, (1.0, -1.0), strict=True):
        link = name.removesuffix("_joint")
        pad = (
            _origin((0.0, 0.0, FINGER_SIZE_M[2] / 2), (0.0, 0.0, 0.0)),
            f'<box size="{_vec(FINGER_SIZE_M)}"/>',
        )
        lines += _link(link, [pad])
        lines += [
            f'  <joint name="{name}" type="prismatic">',
            '    <parent link="gripper_base"/>',
            f'    <child link="{link}"/>',
            f"    {_origin((0.0, 0.0, FLANGE_TO_FINGER_BASE_M), (0.0, 0.0, 0.0))}",
            f'    <axis xyz="{_vec((sign, 0.0, 0.0))}"/>',
            f'    <limit lower="0.0" upper="{_num(finger_stroke_m)}" effort="{_num(FINGER_EFFORT_N)}" '
            f'velocity="{_num(FINGER_VELOCITY_M_S)}"/>',
        ]
        if sign < 0:
            lines.append(f'    <mimic joint="{FINGER_JOINT_NAMES[0]}" multiplier="1.0" offset="0.0"/>')
        lines.append("  </joint>")

    if tcp:
        lines += _link(TCP_LINK, [])
        lines += [
            '  <joint name="tcp_joint" type="fixed">',
            f'    <parent link="{FLANGE_LINK}"/>',
            f'    <child link="{TCP_LINK}"/>',
            f"    {_origin((0.0, 0.0, FLANGE_TO_TCP_M), (0.0, 0.0, 0.0))}",
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def main() -> None:
    """Print the URDF (with the TCP link) to stdout."""
    sys.stdout.write(piper_urdf())


if __name__ == "__main__":
    main()
