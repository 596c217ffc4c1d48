"""Joint-space moves for the intervention: step toward a target configuration at a bounded speed."""

from __future__ import annotations

import numpy as np

from afi_bt.types import FloatArray


def step_toward(current_rad: FloatArray, target_rad: FloatArray, max_step_rad: float) -> FloatArray:
    """The next joint command on a straight joint-space line to `target_rad`, no joint moving more than max_step_rad.

    All joints arrive together (the step is scaled by the joint with the longest way to go), so the EEF follows
    a smooth path instead of one joint finishing first.
    """
    delta = np.asarray(target_rad, dtype=float) - np.asarray(current_rad, dtype=float)
    longest = float(np.max(np.abs(delta))) if delta.size else 0.0
    if longest <= max_step_rad:
        return np.asarray(target_rad, dtype=float).copy()
    return np.asarray(current_rad, dtype=float) + delta * (max_step_rad / longest)


def joint_distance_rad(a: FloatArray, b: FloatArray) -> float:
    """Largest absolute joint difference (the metric `step_toward` moves in)."""
    return float(np.max(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))))
