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

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from bt_manip.control.robot import N_FINGERS

_ZEROS = np.zeros((N_FINGERS, 3))
_ZEROS.setflags(write=False)  # shared by every setpoint that leaves a field out (read-only)


def _as_rows(value: NDArray[np.float64] | None, name: str) -> NDArray[np.float64]:
    """Return ``value`` as a read-only float (3, 3) array copy, zeros when ``None``."""
    if value is None:
        return _ZEROS
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (N_FINGERS, 3):
        array = value.copy()  # fast path for a float (3, 3) array (docs/control.md)
    else:
        array = np.array(value, dtype=float).reshape(N_FINGERS, 3)
    # The sum of nine Python floats is finite iff all are (unless it overflows near 1e308, when
    # the exact check below decides); far cheaper than np.isfinite().all() on a tiny array.
    if not math.isfinite(sum(array.ravel().tolist())) and not np.isfinite(array).all():
        raise ValueError(f"FingertipSetpoint.{name} must be finite, got {array.tolist()}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class FingertipSetpoint:
    """Desired fingertip state for one control step.

    The constructor validates and copies its inputs (anything shaped (3, 3) or 9 numbers; None
    means zeros) and stores read-only float arrays. Hot paths whose values are finite (3, 3)
    float arrays by construction use :meth:`trusted` instead.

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

    @classmethod
    def trusted(
        cls,
        position: NDArray[np.float64],
        velocity: NDArray[np.float64],
        force: NDArray[np.float64],
        acceleration: NDArray[np.float64],
    ) -> FingertipSetpoint:
        """Build a setpoint without validation or copies (timings: docs/control.md).

        For library hot paths only (1 kHz command sampling). The caller guarantees that every
        argument is a finite float64 (3, 3) array (world frame, units as in the attributes) that
        it will not modify afterwards: the arrays are adopted, not copied, and marked read-only.
        Anything that comes from user input goes through the validating constructor instead.
        """
        position.setflags(write=False)
        velocity.setflags(write=False)
        force.setflags(write=False)
        acceleration.setflags(write=False)
        setpoint = object.__new__(cls)
        _set = object.__setattr__
        _set(setpoint, "position", position)
        _set(setpoint, "velocity", velocity)
        _set(setpoint, "force", force)
        _set(setpoint, "acceleration", acceleration)
        return setpoint


@runtime_checkable
class FingertipCommand(Protocol):
    """Anything that yields a setpoint for a given simulation time [s].

    A command that carries the object is an :class:`ObjectCommand`.
    """

    def setpoint(self, t: float) -> FingertipSetpoint:
        """Return the setpoint to track at simulation time ``t`` [s]."""
        ...


@runtime_checkable
class PreparedCommand(FingertipCommand, Protocol):
    """A fingertip command that can do the costly part of its next setpoint ahead of time.

    The real-time control loop calls :meth:`prepare` on the newest posted command right after it
    has sent an action, in the rest of the 1 ms period, with the sample time of the setpoint it
    will ask for next; that setpoint then has less to compute between an observation and the
    action that must follow it (:class:`bt_manip.manipulation.HeldObjectCommand` solves its
    contact-force QP there when one is due). Stepped mode never calls it. A command without
    the method is simply not prepared. It runs on the loop's thread, within the period the
    action leaves (a few hundred microseconds): work longer than that belongs in a planning job.
    """

    def prepare(self, t: float) -> None:
        """Do ahead of time what :meth:`setpoint` ``(t)`` would do at simulation time ``t`` [s].

        An exception is reported like one of :meth:`setpoint`: the loop holds the tips and the
        command's owner is halted.
        """
        ...


@runtime_checkable
class ObjectCommand(FingertipCommand, Protocol):
    """A fingertip command that carries the object and says where it takes it.

    The control loop passes :meth:`commanded_pose` to the pose estimator as its motion prior, so
    that a fast carry does not read as camera frames to reject
    (:class:`bt_manip.manipulation.HeldObjectCommand` is one).
    """

    def commanded_pose(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The object pose commanded at simulation time ``t`` [s]: (position (3,) [m],
        orientation (4,) xyzw), world frame."""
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
