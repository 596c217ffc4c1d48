"""Batched numpy forward kinematics of the Piper's modified-DH chain (the reference FK, vectorised)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from afi_bt.kinematics.piper_description import FLANGE_TO_TCP_M, PIPER_DH, ModifiedDHLink
from afi_bt.types import FloatArray


def _link_constants(links: tuple[ModifiedDHLink, ...]) -> tuple[NDArray[np.float64], ...]:
    alpha = np.array([link.alpha_rad for link in links])
    offset = np.array([link.theta_offset_rad for link in links])
    # The translation of RotX(alpha) TransX(a) RotZ(theta) TransZ(d) does not depend on theta.
    translation = np.array(
        [[link.a_m, -np.sin(link.alpha_rad) * link.d_m, np.cos(link.alpha_rad) * link.d_m] for link in links]
    )
    return np.cos(alpha), np.sin(alpha), offset, translation


_COS_ALPHA, _SIN_ALPHA, _THETA_OFFSET, _TRANSLATION = _link_constants(PIPER_DH)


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
    m = theta.shape[1]
    # Rotation columns as (3, M) arrays and the position as (3, M): every operation runs over M at once,
    # which numpy does far faster than M stacked 3x3 matmuls. The Piper's alphas are 0 and +-pi/2, so terms
    # with a zero sine or cosine are skipped.
    col0 = np.zeros((3, m))
    col1 = np.zeros((3, m))
    col2 = np.zeros((3, m))
    col0[0], col1[1], col2[2] = 1.0, 1.0, 1.0
    position = np.zeros((3, m))
    for i in range(6):
        ca, sa = float(_COS_ALPHA[i]), float(_SIN_ALPHA[i])
        ca = 0.0 if abs(ca) < 1e-12 else ca
        sa = 0.0 if abs(sa) < 1e-12 else sa
        for column, value in zip((col0, col1, col2), _TRANSLATION[i], strict=True):
            if abs(value) > 1e-15:
                position += column * value
        # R_link = [[ct, -st, 0], [st ca, ct ca, -sa], [st sa, ct sa, ca]]; R <- R @ R_link.
        new0 = col0 * ct[i]
        new1 = col0 * -st[i]
        new2 = np.zeros((3, m))
        if ca != 0.0:
            new0 += col1 * (st[i] * ca)
            new1 += col1 * (ct[i] * ca)
            new2 += col2 * ca
        if sa != 0.0:
            new0 += col2 * (st[i] * sa)
            new1 += col2 * (ct[i] * sa)
            new2 -= col1 * sa
        col0, col1, col2 = new0, new1, new2
    tcp = position + flange_to_tcp_m * col2
    return tcp.T.reshape(*lead, 3)
