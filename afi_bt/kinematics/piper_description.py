"""The Piper arm's kinematic description: the one source of truth for the URDF, the MuJoCo model and the FK.

Modified (Craig) Denavit-Hartenberg parameters of firmware S-V1.6-3 and later (`shared/reference/piper.md`).
The vendor's older firmware used theta offsets of -174.22 deg and -100.78 deg for joints 2 and 3; we follow the
newer table, which gives the documented check value (flange at x=56.128 mm, z=213.266 mm, ry=85 deg at zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from afi_bt.types import FloatArray


@dataclass(frozen=True)
class ModifiedDHLink:
    """One row of a modified DH table: T(i-1 -> i) = RotX(alpha) TransX(a) RotZ(theta + offset) TransZ(d)."""

    a_m: float
    alpha_rad: float
    theta_offset_rad: float
    d_m: float


PIPER_DH: tuple[ModifiedDHLink, ...] = (
    ModifiedDHLink(0.0, 0.0, 0.0, 0.123),
    ModifiedDHLink(0.0, -math.pi / 2, math.radians(-172.22), 0.0),
    ModifiedDHLink(0.28503, 0.0, math.radians(-102.78), 0.0),
    ModifiedDHLink(-0.02198, math.pi / 2, 0.0, 0.25075),
    ModifiedDHLink(0.0, -math.pi / 2, 0.0, 0.0),
    ModifiedDHLink(0.0, math.pi / 2, 0.0, 0.091),
)

#: Joint limits (rad), lower and upper, J1..J6. J3 follows the vendor SDK (-2.967); Menagerie has -2.697.
#: J4 and J6 follow the SDK (+-1.745, +-2.094), the tighter of the vendor's figures.
PIPER_JOINT_LIMITS_RAD: FloatArray = np.array(
    [[-2.618, 2.618], [0.0, 3.14], [-2.967, 0.0], [-1.745, 1.745], [-1.22, 1.22], [-2.094, 2.094]]
)

#: The fingers sit 0.13503 m beyond the link-6 flange (vendor URDF); the tool-centre point we grasp with is
#: between the finger pads, a little further out.
FLANGE_TO_FINGER_BASE_M = 0.13503
FLANGE_TO_TCP_M = 0.145

#: Gripper: total opening 0 .. 0.07 m, two mirrored prismatic fingers of 0 .. 0.035 m each.
GRIPPER_MAX_OPENING_M = 0.07

#: A comfortable "ready" pose (rad): gripper above the table in front of the base, tool tilted about 46 deg
#: off vertical (straight down is only reachable close to the table, given J5 +-1.22 rad).
PIPER_HOME_RAD: FloatArray = np.array([0.0, 1.2, -1.2, 0.0, 0.9, 0.0])


def dh_link_transform(link: ModifiedDHLink, joint_rad: float) -> FloatArray:
    """The 4x4 transform of one modified-DH link at joint angle `joint_rad` (the formula in piper.md)."""
    t = joint_rad + link.theta_offset_rad
    ct, st = math.cos(t), math.sin(t)
    ca, sa = math.cos(link.alpha_rad), math.sin(link.alpha_rad)
    return np.array(
        [
            [ct, -st, 0.0, link.a_m],
            [st * ca, ct * ca, -sa, -sa * link.d_m],
            [st * sa, ct * sa, ca, ca * link.d_m],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_flange_pose(joints_rad: FloatArray) -> FloatArray:
    """Flange (link 6) pose in the base frame by chaining the DH transforms: the independent reference FK."""
    pose = np.eye(4)
    for link, q in zip(PIPER_DH, np.asarray(joints_rad, dtype=float), strict=True):
        pose = pose @ dh_link_transform(link, float(q))
    return pose


def dh_tcp_position(joints_rad: FloatArray) -> FloatArray:
    """Tool-centre point (FLANGE_TO_TCP_M along the flange z axis) in the base frame, in m."""
    pose = dh_flange_pose(joints_rad)
    return pose[:3, 3] + FLANGE_TO_TCP_M * pose[:3, 2]
