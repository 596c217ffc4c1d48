"""Candidate scoring: cumulative SAF cost of each VLA chunk's EEF trajectory, argmin over N x K."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from afi_bt.saf.field import AffordanceField
from afi_bt.types import ACTION_DIM, NUM_ARM_JOINTS, FloatArray

#: Joint values this far beyond a limit (rad) still count as within it (float round-off from the policy).
LIMIT_TOLERANCE_RAD = 1e-6


@dataclass(frozen=True)
class ScoreResult:
    """The scored candidates.

    Attributes:
        costs: (N, K) cumulative SAF cost of each chunk's trajectory; +inf for rejected ones.
        best_index: (i, k) of the lowest cost (lowest flat index on ties), or None when all are rejected.
        best_cost: that cost (+inf when all are rejected).
        rejected: (i, k) -> why that chunk was rejected.
    """

    costs: NDArray[np.float64]
    best_index: tuple[int, int] | None
    best_cost: float
    rejected: dict[tuple[int, int], str] = field(default_factory=dict)

    @property
    def all_rejected(self) -> bool:
        return self.best_index is None


def score_candidates(
    chunks: FloatArray,
    forward_positions: Callable[[FloatArray], FloatArray],
    field: AffordanceField,
    joint_limits_rad: FloatArray,
) -> ScoreResult:
    """Score action chunks by V(xi) = sum_j V_SAF(FK(q_j)) and pick the argmin over all of them.

    Args:
        chunks: (N, K, H, 7) chunks per waypoint (6 joint targets in rad, then the gripper opening), or
            (M, H, 7), scored as N = M waypoints with K = 1 (costs (M, 1), best_index (m, 0)).
        forward_positions: batched FK, joints (..., 6) rad -> tool-centre points (..., 3) m. Called once,
            for all N*K*H configurations.
        field: the SAF.
        joint_limits_rad: (6, 2) lower and upper limits.

    A chunk holding NaN or inf anywhere, or a joint target outside its limits, is rejected (cost +inf) with
    a reason naming the first offending step and joint.
    """
    array = np.asarray(chunks, dtype=np.float64)
    if array.ndim == 3:
        array = array[:, None]
    if array.ndim != 4 or array.shape[-1] != ACTION_DIM:
        raise ValueError(
            f"chunks must be (N, K, H, {ACTION_DIM}) or (M, H, {ACTION_DIM}), got {np.shape(chunks)}"
        )
    limits = np.asarray(joint_limits_rad, dtype=np.float64)
    if limits.shape != (NUM_ARM_JOINTS, 2):
        raise ValueError(f"joint_limits_rad must be (6, 2), got {limits.shape}")
    n, k, h, _ = array.shape
    joints = array[..., :NUM_ARM_JOINTS]
    finite = np.asarray(np.isfinite(array).all(axis=-1), dtype=bool)  # (N, K, H)
    with np.errstate(invalid="ignore"):
        low = joints < limits[:, 0] - LIMIT_TOLERANCE_RAD
        high = joints > limits[:, 1] + LIMIT_TOLERANCE_RAD
    out_of_limits = low | high  # (N, K, H, 6)
    bad = ~finite.all(axis=-1) | out_of_limits.any(axis=(-1, -2))  # (N, K)
    rejected = {
        (int(i), int(j)): _reason(array[i, j], finite[i, j], low[i, j], high[i, j], limits)
        for i, j in np.argwhere(bad)
    }
    # Rejected chunks still go through the one batched FK call (bad values zeroed), so it stays one call.
    safe = np.where(np.isfinite(joints), joints, 0.0)
    positions = np.asarray(forward_positions(safe.reshape(-1, NUM_ARM_JOINTS)), dtype=np.float64)
    if positions.shape != (n * k * h, 3):
        raise ValueError(f"forward_positions returned shape {positions.shape}, expected ({n * k * h}, 3)")
    costs = field.query(positions).reshape(n, k, h).sum(axis=-1)
    costs[bad] = np.inf
    if bad.all():
        return ScoreResult(costs, None, float("inf"), rejected)
    flat = int(np.argmin(costs))
    best = (flat // k, flat % k)
    return ScoreResult(costs, best, float(costs[best]), rejected)


def _reason(
    chunk: NDArray[np.float64],
    finite: NDArray[np.bool_],
    low: NDArray[np.bool_],
    high: NDArray[np.bool_],
    limits: NDArray[np.float64],
) -> str:
    """Why one (H, 7) chunk was rejected: the first non-finite step, else the first out-of-limit joint."""
    if not finite.all():
        step = int(np.argmin(finite))
        column = int(np.argmin(np.isfinite(chunk[step])))
        what = f"J{column + 1}" if column < NUM_ARM_JOINTS else "the gripper"
        return f"non-finite value ({chunk[step, column]}) for {what} at step {step}"
    step, joint = (int(v) for v in np.argwhere(low | high)[0])
    value = chunk[step, joint]
    lo, hi = limits[joint]
    return f"J{joint + 1} at step {step} is {value:.3f} rad, outside its limits [{lo:.3f}, {hi:.3f}]"
