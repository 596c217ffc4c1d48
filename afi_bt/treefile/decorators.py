"""Decorators the YAML trees offer beyond py_trees': rate limiting and timeouts counted in control ticks."""

from __future__ import annotations

import math
import typing

from py_trees import behaviour, common, decorators


def ticks_for(duration_s: float, control_period_s: float) -> int:
    """The number of control ticks that cover `duration_s` (at least one), rounding up."""
    # The epsilon keeps 0.5 s / 0.1 s at 5 ticks despite float error.
    return max(1, math.ceil(duration_s / control_period_s - 1e-9))


class RateLimit(decorators.Decorator):
    """Tick the child at most once every `period_ticks` ticks; in between, return its last status.

    The first tick, and the first after the child was interrupted (stopped with INVALID), tick the child; the
    next `period_ticks - 1` ticks of this decorator leave the child alone and reflect the status it returned
    then (RUNNING, SUCCESS or FAILURE alike). Ticks are counted on this decorator, so a rate limit below a branch that is not ticked
    every control tick is slower still: the limit is an upper bound.

    Args:
        name: the decorator's name.
        child: the behaviour or subtree to rate-limit.
        period_ticks: tick the child on every `period_ticks`-th tick of this decorator (1: every tick).
    """

    def __init__(self, name: str, child: behaviour.Behaviour, period_ticks: int) -> None:
        if period_ticks < 1:
            raise ValueError(f"period_ticks must be at least 1, got {period_ticks}")
        super().__init__(name=name, child=child)
        self.period_ticks = period_ticks
        self.ticks_since_child = 0
        self.child_ticks = 0

    def tick(self) -> typing.Iterator[behaviour.Behaviour]:
        due = self.ticks_since_child >= self.period_ticks or self.decorated.status == common.Status.INVALID
        if due:
            self.ticks_since_child = 1
            self.child_ticks += 1
            yield from decorators.Decorator.tick(self)
        else:
            self.ticks_since_child += 1
            # A plain behaviour's tick: update() reflects the child's last status without ticking it.
            yield from behaviour.Behaviour.tick(self)

    def update(self) -> common.Status:
        status = self.decorated.status
        if self.ticks_since_child == 1:
            self.feedback_message = f"ticked child: {status.value} (every {self.period_ticks} ticks)"
        else:
            left = self.period_ticks - self.ticks_since_child + 1
            self.feedback_message = f"holding child's {status.value}; next child tick in {left} tick(s)"
        return status


class TickTimeout(decorators.Decorator):
    """Fail the child if it is still RUNNING after `max_ticks` ticks of this decorator (tree time, not wall time).

    A simulated episode runs faster than real time, so the timeout is counted in control ticks: it fires at the
    same step however fast the machine is. Returns the child's status until then; FAILURE (and the child is
    stopped) once the child has run `max_ticks` ticks without finishing.

    Args:
        name: the decorator's name.
        child: the behaviour or subtree to time.
        max_ticks: ticks the child may stay RUNNING.
        period_s: seconds per tick, for the feedback message.
    """

    def __init__(self, name: str, child: behaviour.Behaviour, max_ticks: int, period_s: float = 0.1) -> None:
        if max_ticks < 1:
            raise ValueError(f"max_ticks must be at least 1, got {max_ticks}")
        super().__init__(name=name, child=child)
        self.max_ticks = max_ticks
        self.period_s = period_s
        self.ticks = 0

    def initialise(self) -> None:
        self.ticks = 0
        self.feedback_message = ""

    def update(self) -> common.Status:
        self.ticks += 1
        status = self.decorated.status
        if status == common.Status.RUNNING and self.ticks >= self.max_ticks:
            self.feedback_message = f"timed out after {self.ticks} ticks ({self.ticks * self.period_s:.2f} s)"
            self.decorated.stop(common.Status.INVALID)
            return common.Status.FAILURE
        if status == common.Status.RUNNING:
            left = self.max_ticks - self.ticks
            self.feedback_message = f"child running, {left} tick(s) ({left * self.period_s:.2f} s) left"
        else:
            self.feedback_message = f"child finished ({status.value}) after {self.ticks} tick(s)"
        return status
