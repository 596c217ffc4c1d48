"""The safety filter between every plugin and the motors: joint limits, speed limits, NaN rejection, a watchdog."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from afi_bt.kinematics.piper_description import GRIPPER_MAX_OPENING_M
from afi_bt.types import NUM_ARM_JOINTS, FloatArray


@dataclass
class FilterReport:
    """What the filter did to one action (empty `notes` = passed unchanged)."""

    joints_rad: FloatArray
    gripper_opening_m: float
    notes: list[str] = field(default_factory=list)


class SafetyFilter:
    """Make any action safe to send: finite, within joint limits, at most `max_joint_step_rad` per tick.

    A non-finite action (NaN, inf, wrong shape) is replaced by holding the last safe command. The watchdog
    (when `watchdog_s` is set) calls `stop()` on the driver if no command passes for that long, e.g. because a
    plugin hangs, and refuses further commands until `rearm()`.

    Args:
        joint_limits_rad: (6, 2) lower and upper limits.
        max_joint_step_rad: the largest change of any joint target between two ticks.
        stop: called by the watchdog (the driver's `stop`).
        watchdog_s: seconds without a command before the watchdog stops the arm; None disables it.
        max_gripper_opening_m: the gripper command is clamped to [0, this].
    """

    def __init__(
        self,
        joint_limits_rad: FloatArray,
        max_joint_step_rad: float,
        stop: object = None,
        watchdog_s: float | None = None,
        max_gripper_opening_m: float = GRIPPER_MAX_OPENING_M,
    ) -> None:
        self.limits = np.asarray(joint_limits_rad, dtype=float)
        if self.limits.shape != (NUM_ARM_JOINTS, 2) or np.any(self.limits[:, 0] >= self.limits[:, 1]):
            raise ValueError(
                f"joint_limits_rad must be (6, 2) with lower < upper, got {self.limits.tolist()}"
            )
        if max_joint_step_rad <= 0:
            raise ValueError(f"max_joint_step_rad must be positive, got {max_joint_step_rad}")
        self.max_step = float(max_joint_step_rad)
        self.max_gripper = float(max_gripper_opening_m)
        self._last: FloatArray | None = None
        self._last_gripper = 0.0
        self._stop = stop
        self._watchdog_s = watchdog_s
        self._last_kick = time.monotonic()
        self._tripped = threading.Event()
        self._closed = threading.Event()
        self._thread: threading.Thread | None = None
        if watchdog_s is not None:
            self._thread = threading.Thread(target=self._watch, name="afi-watchdog", daemon=True)
            self._thread.start()

    @property
    def tripped(self) -> bool:
        return self._tripped.is_set()

    def start_from(self, joints_rad: FloatArray, gripper_opening_m: float) -> None:
        """Anchor the speed limit at the measured state (episode start)."""
        self._last = np.clip(np.asarray(joints_rad, dtype=float), self.limits[:, 0], self.limits[:, 1])
        self._last_gripper = float(np.clip(gripper_opening_m, 0.0, self.max_gripper))
        self._last_kick = time.monotonic()

    def filter(self, action: FloatArray | None) -> FilterReport:
        """The safe version of `action` ((7,): 6 joint targets + gripper opening), with notes on what changed."""
        if self._last is None:
            raise RuntimeError("SafetyFilter.start_from() must be called with the measured state first")
        if self.tripped:
            raise RuntimeError("the watchdog stopped the arm; call rearm() after finding out why")
        notes: list[str] = []
        a = None if action is None else np.asarray(action, dtype=float).reshape(-1)
        if a is None or a.shape != (NUM_ARM_JOINTS + 1,) or not np.all(np.isfinite(a)):
            if action is not None:
                notes.append(
                    f"rejected non-finite or malformed action {np.asarray(action).tolist()!r}: holding"
                )
            joints, gripper = self._last.copy(), self._last_gripper
        else:
            joints, gripper = a[:NUM_ARM_JOINTS], float(a[NUM_ARM_JOINTS])
            clamped = np.clip(joints, self.limits[:, 0], self.limits[:, 1])
            if np.any(clamped != joints):
                bad = np.flatnonzero(clamped != joints)
                notes.append(f"joint(s) {[int(j) + 1 for j in bad]} clamped to their limits")
            step = np.clip(clamped - self._last, -self.max_step, self.max_step)
            joints = self._last + step
            if np.any(np.abs(clamped - self._last) > self.max_step + 1e-12):
                notes.append(f"speed limited to {self.max_step:.3f} rad per tick")
            if not 0.0 <= gripper <= self.max_gripper:
                notes.append(f"gripper {gripper:.3f} m clamped to [0, {self.max_gripper}]")
                gripper = float(np.clip(gripper, 0.0, self.max_gripper))
        self._last, self._last_gripper = joints, gripper
        self._last_kick = time.monotonic()
        return FilterReport(joints.copy(), gripper, notes)

    def rearm(self) -> None:
        self._tripped.clear()
        self._last_kick = time.monotonic()

    def close(self) -> None:
        """Stop the watchdog thread."""
        self._closed.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)

    def _watch(self) -> None:
        assert self._watchdog_s is not None
        while not self._closed.wait(min(0.05, self._watchdog_s / 4)):
            if not self.tripped and time.monotonic() - self._last_kick > self._watchdog_s:
                self._tripped.set()
                if callable(self._stop):
                    self._stop()
