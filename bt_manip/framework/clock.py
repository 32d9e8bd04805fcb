"""Clocks: simulation time is the only time library code reads.

Timeouts, trajectories and event logs all ask a :class:`Clock` for the time, so episodes are
deterministic and run faster than real time. The runner owns a :class:`SimulationClock` and
advances it by one physics step (1 ms) per control step; tests use a :class:`FakeClock` they
advance by hand, so time-based behaviour is tested instantly.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from bt_manip.control.robot import TIME_STEP_S
from bt_manip.validators import positive_number


@runtime_checkable
class Clock(Protocol):
    """Anything that tells the current simulation time."""

    def now(self) -> float:
        """Current simulation time [s]."""
        ...


class SimulationClock:
    """Simulation time counted in physics steps: ``now() = step * time_step_s``.

    Args:
        time_step_s: physics step [s]; default the TriFinger platform's
            (:data:`bt_manip.control.robot.TIME_STEP_S`).
    """

    def __init__(self, time_step_s: float = TIME_STEP_S) -> None:
        self.time_step_s = positive_number(time_step_s, "time_step_s")
        self.step = 0

    def now(self) -> float:
        """Simulation time of the current step [s]."""
        return self.step * self.time_step_s

    def set_step(self, step: int) -> None:
        """Jump to physics step ``step`` (e.g. the platform's returned time index)."""
        if step < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        self.step = int(step)


class FakeClock:
    """A clock moved by hand, for tests.

    Args:
        start_s: initial time [s].
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self.t = float(start_s)

    def now(self) -> float:
        """Current time [s]."""
        return self.t

    def advance(self, dt_s: float) -> float:
        """Move time forward by ``dt_s`` seconds; returns the new time."""
        if dt_s < 0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s!r}")
        self.t += dt_s
        return self.t
