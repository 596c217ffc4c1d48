"""Memory-trap detection: the paper's dual criterion on the EEF history (stuck AND far from the target).

An optional third check asks the joints to be still as well: a policy that turns an object in the hand by the
wrist (the pen upright in slot_pen) barely moves the TCP, but it is working, not trapped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afi_bt.types import FloatArray


@dataclass(frozen=True)
class TrapCheck:
    """The verdict of one trap check, with the numbers that decided it.

    Attributes:
        trapped: both criteria hold: the EEF moved less than eps_stuck over the window and is farther than
            eps_far from the target centroid.
        displacement_m: ||p_t - p_(t - window)||, m; NaN while the history does not cover the window.
        joint_motion_rad: max_i |q_i,t - q_i,(t - window)|, rad; NaN without joints or a filled window.
        distance_m: ||p_t - c_target||, m; NaN without a target centroid or history.
        window_filled: the history reaches back at least `window_s` from its last sample.
        reason: one sentence for a behaviour's feedback message.
    """

    trapped: bool
    displacement_m: float
    distance_m: float
    window_filled: bool
    reason: str
    joint_motion_rad: float = float("nan")


def detect_memory_trap(
    times_s: FloatArray,
    positions_m: FloatArray,
    target_centroid_m: FloatArray | None,
    window_s: float,
    eps_stuck_m: float,
    eps_far_m: float,
    joints_rad: FloatArray | None = None,
    eps_joint_rad: float | None = None,
) -> TrapCheck:
    """Check the dual criterion at the newest sample of an EEF history.

    p_t is the last position; p_(t - window) the newest sample at least `window_s` older (so the compared span
    always covers the whole window). Trapped iff displacement < eps_stuck_m AND distance > eps_far_m. Never
    trapped while the history is shorter than the window or when there is no target centroid: stillness
    alone (grasping, waiting) is no evidence of a trap.

    Args:
        times_s: (T,) non-decreasing sample times, s.
        positions_m: (T, 3) EEF positions, m, base frame.
        target_centroid_m: (3,) the stage target's centroid, or None when the target is not seen.
        window_s: Delta t, s (> 0).
        eps_stuck_m: displacement threshold, m.
        eps_far_m: distance-to-target threshold, m.
        joints_rad: (T, n) joint positions at the same samples; needed with `eps_joint_rad`.
        eps_joint_rad: when given, also require every joint to have moved less than this over the window.
    """
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    positions = np.asarray(positions_m, dtype=np.float64)
    if positions.shape != (len(times), 3):
        raise ValueError(f"positions_m must be ({len(times)}, 3) to match times_s, got {positions.shape}")
    if not window_s > 0:
        raise ValueError(f"window_s must be > 0 s, got {window_s}")
    if not (eps_stuck_m >= 0 and eps_far_m >= 0):
        raise ValueError(f"eps_stuck_m and eps_far_m must be >= 0 m, got {eps_stuck_m} and {eps_far_m}")
    if eps_joint_rad is not None:
        if joints_rad is None or len(joints_rad) != len(times):
            raise ValueError("eps_joint_rad needs joints_rad with one row per sample of times_s")
        if not eps_joint_rad > 0:
            raise ValueError(f"eps_joint_rad must be > 0 rad, got {eps_joint_rad}")
    if len(times) > 1 and np.any(np.diff(times) < 0):
        raise ValueError("times_s must be non-decreasing (oldest sample first)")
    nan = float("nan")
    if len(times) == 0:
        return TrapCheck(False, nan, nan, False, f"no EEF history yet (window {window_s:.2f} s)")
    now = positions[-1]
    distance = (
        nan if target_centroid_m is None else float(np.linalg.norm(now - np.asarray(target_centroid_m)))
    )
    covered = float(times[-1] - times[0])
    # The newest sample that is at least window_s older than the last one.
    earlier = int(np.searchsorted(times, times[-1] - window_s, side="right")) - 1
    if earlier < 0:
        return TrapCheck(
            False, nan, distance, False, f"history covers {covered:.2f} s of the {window_s:.2f} s window"
        )
    displacement = float(np.linalg.norm(now - positions[earlier]))
    span = float(times[-1] - times[earlier])
    moved = f"moved {displacement:.3f} m in {span:.2f} s"
    if target_centroid_m is None:
        return TrapCheck(False, displacement, nan, True, f"{moved}; no target centroid, cannot judge a trap")
    far = f"{distance:.3f} m from the target"
    joint_motion = nan
    if joints_rad is not None and len(joints_rad) == len(times):
        joints = np.asarray(joints_rad, dtype=np.float64)
        joint_motion = float(np.abs(joints[-1] - joints[earlier]).max())

    def verdict(trapped: bool, reason: str) -> TrapCheck:
        return TrapCheck(trapped, displacement, distance, True, reason, joint_motion)

    if displacement >= eps_stuck_m:
        return verdict(False, f"{moved} (>= eps_stuck {eps_stuck_m:.3f} m): moving")
    if distance <= eps_far_m:
        return verdict(False, f"stuck ({moved}) but {far} (<= eps_far {eps_far_m:.3f} m): near the goal")
    if eps_joint_rad is not None and joint_motion >= eps_joint_rad:
        return verdict(
            False,
            f"TCP still ({moved}) but a joint turned {joint_motion:.3f} rad (>= eps_joint "
            f"{eps_joint_rad:.3f} rad): working in place",
        )
    return verdict(True, f"stuck ({moved} < {eps_stuck_m:.3f} m) and {far} (> {eps_far_m:.3f} m): trap")
