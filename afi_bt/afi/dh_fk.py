"""Batched numpy forward kinematics of the Piper's modified-DH chain (the reference FK, vectorised)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from afi_bt.kinematics.piper_description import FLANGE_TO_TCP_M, PIPER_DH, ModifiedDHLink
from afi_bt.types import FloatArray


def _link_constants(links: tuple[ModifiedDHLink, ...]) -> tuple[NDArray[np.float64], ...]:
    alpha = np.array([link.alpha_rad for link in links])
    offset = np.array([link.theta_offset_rad for link in links])
    # Exact zeros for the Piper's 0 and +-pi/2 twists, so no round-off term leaks in.
    cos_alpha = np.where(np.abs(np.cos(alpha)) < 1e-12, 0.0, np.cos(alpha))
    sin_alpha = np.where(np.abs(np.sin(alpha)) < 1e-12, 0.0, np.sin(alpha))
    return cos_alpha, sin_alpha, offset


_COS_ALPHA, _SIN_ALPHA, _THETA_OFFSET = _link_constants(PIPER_DH)


def _combine(a: float, u: Any, b: float, v: Any) -> Any:
    """a u + b v, skipping the terms whose coefficient is 0 (the Piper's twists are 0 and +-pi/2)."""
    if a == 0.0:
        return v * b if b != 1.0 else v
    if b == 0.0:
        return u * a if a != 1.0 else u
    return a * u + b * v


def dh_tcp_positions(joints_rad: FloatArray, flange_to_tcp_m: float = FLANGE_TO_TCP_M) -> NDArray[np.float64]:
    """Tool-centre points (..., 3) in m, base frame, for joint angles (..., 6) in rad; one batched pass.

    Same chain as `afi_bt.kinematics.piper_description.dh_tcp_position`, evaluated for all M configurations
    at once (a loop over the 6 links, none over configurations).
    """
    q = np.asarray(joints_rad, dtype=np.float64)
    if q.shape[-1:] != (6,):
        raise ValueError(f"joints must have a last axis of 6 (J1..J6), got shape {q.shape}")
    lead = q.shape[:-1]
    theta = (q.reshape(-1, 6) + _THETA_OFFSET).T
    ct, st = np.cos(theta), np.sin(theta)
    # Carry the TCP point from the flange frame back to the base, link by link: frame i to i-1 is
    # RotX(alpha) TransX(a) RotZ(theta) TransZ(d) applied to a point, which needs far fewer products than
    # composing rotation matrices. x, y, z stay (M,) arrays (or plain numbers while still constant).
    x: Any = 0.0
    y: Any = 0.0
    z: Any = flange_to_tcp_m
    for i in reversed(range(6)):
        z = z + PIPER_DH[i].d_m
        # While x = y = 0 the point is on the joint axis and the rotation leaves it where it is (joint 6).
        if not (isinstance(x, float) and isinstance(y, float) and x == 0.0 and y == 0.0):
            x, y = ct[i] * x - st[i] * y, st[i] * x + ct[i] * y
        if PIPER_DH[i].a_m != 0.0:
            x = x + PIPER_DH[i].a_m
        ca, sa = float(_COS_ALPHA[i]), float(_SIN_ALPHA[i])
        y, z = _combine(ca, y, -sa, z), _combine(sa, y, ca, z)
    out = np.empty((theta.shape[1], 3))
    out[:, 0], out[:, 1], out[:, 2] = x, y, z
    return out.reshape(*lead, 3)
