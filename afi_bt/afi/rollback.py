"""Rollback choice: the lowest-cost EEF position of the recent history (the paper's argmin over P_hist)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afi_bt.saf.field import AffordanceField
from afi_bt.types import FloatArray

#: Costs within this of the minimum count as tied (the field is float32 and trilinear).
TIE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class RollbackChoice:
    """Where to roll back to.

    Attributes:
        index: row of the chosen position in the history (0 = oldest).
        position_m: (3,) the chosen EEF position, m.
        cost: its SAF cost.
    """

    index: int
    position_m: FloatArray
    cost: float


def select_rollback_point(history_positions_m: FloatArray, field: AffordanceField) -> RollbackChoice:
    """argmin over the history of V_SAF(p); ties go to the most recent position.

    The most recent of equally good positions is the cheapest to return to (the shortest stretch of the
    trajectory to undo) and the one the robot's current state is most like. Positions outside the grid or
    NaN cost 1.0 and so are chosen only if nothing better exists.

    Args:
        history_positions_m: (T, 3) EEF positions, oldest first, T >= 1.
        field: the current SAF.
    """
    history = np.asarray(history_positions_m, dtype=np.float64)
    if history.ndim != 2 or history.shape[1] != 3 or len(history) == 0:
        raise ValueError(f"the rollback history must be a non-empty (T, 3) array, got shape {history.shape}")
    costs = field.query(history)
    tied = np.flatnonzero(costs <= costs.min() + TIE_TOLERANCE)
    index = int(tied[-1])
    return RollbackChoice(index, history[index].copy(), float(costs[index]))
