"""Fingertip commands: what a primitive asks of the impedance controller.

A primitive never writes torques. It writes a :class:`FingertipCommand` into the run context; the
runner samples it at every 1 kHz control step (on simulation time) and hands the resulting
:class:`FingertipSetpoint` to the impedance controller. Between two tree ticks the controller thus
keeps tracking a trajectory, not a frozen point.

Conventions: all arrays have one row per finger (finger 0, 120, 240), world frame, SI units
(metres, metres per second, newtons). ``force`` is the force the fingertip exerts *on the object*
(the ``f_j`` of eq. (1) in the seed report).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

N_FINGERS = 3


def _as_rows(value: NDArray[np.float64] | None, name: str) -> NDArray[np.float64]:
    """Return ``value`` as a read-only float (3, 3) array, zeros when ``None``."""
    if value is None:
        array = np.zeros((N_FINGERS, 3))
    else:
        array = np.array(value, dtype=float).reshape(N_FINGERS, 3)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"FingertipSetpoint.{name} must be finite, got {array.tolist()}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class FingertipSetpoint:
    """Desired fingertip state for one control step.

    Attributes:
        position: (3, 3) desired tip positions x_d, world frame [m].
        velocity: (3, 3) desired tip velocities xd_dot, world frame [m/s].
        force: (3, 3) feed-forward contact forces f_j exerted on the object, world frame [N].
        acceleration: (3, 3) desired tip accelerations, world frame [m/s^2]; lets the controller
            feed the arm inertia forward. Zeros when unknown.
    """

    position: NDArray[np.float64]
    velocity: NDArray[np.float64] = field(default=None)  # type: ignore[assignment]
    force: NDArray[np.float64] = field(default=None)  # type: ignore[assignment]
    acceleration: NDArray[np.float64] = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "force", "acceleration"):
            object.__setattr__(self, name, _as_rows(getattr(self, name), name))


@runtime_checkable
class FingertipCommand(Protocol):
    """Anything that yields a setpoint for a given simulation time [s]."""

    def setpoint(self, t: float) -> FingertipSetpoint:
        """Return the setpoint to track at simulation time ``t`` [s]."""
        ...


@dataclass(frozen=True)
class HoldPosition:
    """Hold the fingertips still at fixed positions with no contact force.

    This is the safe command: a primitive that is halted, fails or raises leaves the fingers
    holding where they are, never pressing with stale forces.
    """

    position: NDArray[np.float64]

    def setpoint(self, t: float) -> FingertipSetpoint:  # noqa: ARG002 - time-invariant
        return FingertipSetpoint(position=self.position)
