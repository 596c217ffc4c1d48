"""A fixed-capacity ring buffer of recent EEF positions and joint configurations (the paper's P_hist)."""

from __future__ import annotations

import numpy as np

from afi_bt.types import NUM_ARM_JOINTS, FloatArray


class EEFHistory:
    """The last `capacity` (time, EEF position, joints) samples, oldest first when read.

    Args:
        capacity: how many samples to keep (at 10 Hz, 300 = 30 s).
    """

    def __init__(self, capacity: int = 300) -> None:
        if capacity < 2:
            raise ValueError(f"EEFHistory capacity must be at least 2, got {capacity}")
        self.capacity = capacity
        self._times_s = np.zeros(capacity)
        self._positions_m = np.zeros((capacity, 3))
        self._joints_rad = np.zeros((capacity, NUM_ARM_JOINTS))
        self._next = 0
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def append(self, time_s: float, position_m: FloatArray, joints_rad: FloatArray) -> None:
        i = self._next
        self._times_s[i] = time_s
        self._positions_m[i] = position_m
        self._joints_rad[i] = joints_rad
        self._next = (i + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)

    def clear(self) -> None:
        """Forget everything (after an intervention, so the trap window starts afresh)."""
        self._next = 0
        self._count = 0

    def _order(self) -> np.ndarray:
        start = (self._next - self._count) % self.capacity
        return (start + np.arange(self._count)) % self.capacity

    def arrays(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(times_s, positions_m, joints_rad), oldest first, ordered once."""
        order = self._order()
        return self._times_s[order], self._positions_m[order], self._joints_rad[order]

    @property
    def times_s(self) -> FloatArray:
        return self._times_s[self._order()]

    @property
    def positions_m(self) -> FloatArray:
        return self._positions_m[self._order()]

    @property
    def joints_rad(self) -> FloatArray:
        return self._joints_rad[self._order()]

    def latest_position_m(self) -> FloatArray | None:
        return None if self._count == 0 else self._positions_m[(self._next - 1) % self.capacity].copy()
