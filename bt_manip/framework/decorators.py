"""Decorators that need bt_manip's clock (py_trees' own ``Timeout`` reads ``time.monotonic``).

Everything else (Retry, Repeat, Inverter, FailureIsSuccess) is used from py_trees unchanged.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from bt_manip.framework.clock import Clock


class SimTimeout(py_trees.decorators.Decorator):
    """Fail and halt the child when it has run longer than ``duration_s`` of simulation time.

    The clock starts when the decorator starts (first tick after being idle or finished). The
    check happens on each tick: with the tree ticking every ``dt`` the child is halted at most
    ``dt`` after the deadline.

    Args:
        name: display name.
        child: the decorated behaviour.
        duration_s: time limit [s] of simulation time, >= 0.
        clock: the episode clock (``context.clock``).
    """

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, duration_s: float, clock: Clock
    ) -> None:
        if not duration_s >= 0.0:
            raise ValueError(f"duration_s must be >= 0, got {duration_s!r}")
        super().__init__(name=name, child=child)
        self.duration_s = float(duration_s)
        self.clock = clock
        self.deadline_s = 0.0
        self.timed_out = False

    def initialise(self) -> None:
        self.deadline_s = self.clock.now() + self.duration_s
        self.timed_out = False
        self.feedback_message = ""

    def update(self) -> Status:
        now = self.clock.now()
        if self.decorated.status == Status.RUNNING and now >= self.deadline_s:
            self.timed_out = True
            self.feedback_message = f"timeout: ran {self.duration_s:g} s of simulation time"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.deadline_s - now:.3f} s left"
        return self.decorated.status
