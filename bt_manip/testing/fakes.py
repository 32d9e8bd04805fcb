"""Small fakes for testing trees without the simulator.

``make_fake_context()`` returns a :class:`~bt_manip.framework.context.Context` whose platform,
kinematics
and controller are tiny numpy models with the real methods' names and shapes:

* :class:`FakeKinematics`: the fingertip positions *are* the joint positions, reshaped (3, 3).
* :class:`FakeController`: ``tau = kp (x_d - x) + f`` (joint space = tip space here).
* :class:`FakePlatform`: first-order joints ``dq = gain * tau``; the object stays where it was
  put unless a test moves it; every applied action is recorded in ``torques``.

They are for framework tests and third-party primitive tests (e.g. with
``bt_manip.framework.registry.Registry`` and ``bt_manip.framework.build.build``); nothing here
models physics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bt_manip.control.command import FingertipSetpoint
from bt_manip.control.robot import TIME_STEP_S, TORQUE_LIMIT_NM
from bt_manip.framework.clock import SimulationClock
from bt_manip.framework.context import Context


@dataclass
class FakePose:
    """Pose with ``position`` (3,) [m] and ``orientation`` (4,) xyzw, plus ``timestamp`` [s]."""

    position: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 0.0, 0.01]))
    orientation: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    timestamp: float = 0.0


class FakeKinematics:
    """Tip positions (3, 3) [m] equal to the joint vector reshaped: trivial but checkable."""

    def tip_positions(self, q: Any = None) -> NDArray[np.float64]:
        return np.asarray(q, dtype=float).reshape(3, 3).copy()


class FakeController:
    """``tau = kp * (x_d - x) + f`` in the fake's joint = tip space, clipped to the torque limit."""

    def __init__(self, kp: float = 5.0) -> None:
        self.kp = kp
        self.setpoints: list[FingertipSetpoint] = []

    def torques(self, q: Any, dq: Any, setpoint: FingertipSetpoint) -> NDArray[np.float64]:
        self.setpoints.append(setpoint)
        q = np.asarray(q, dtype=float)
        tau = self.kp * (setpoint.position.reshape(9) - q) + setpoint.force.reshape(9)
        return np.clip(tau, -TORQUE_LIMIT_NM, TORQUE_LIMIT_NM)


class FakePlatform:
    """TriFinger-platform-shaped fake: ``append_desired_action`` advances one ``time_step_s``.

    Args:
        q0: (9,) initial joint positions; default a spread of small values.
        object_pose: initial (and, unless changed, constant) object pose.
        gain: joint velocity per torque [rad/s per N m].
    """

    time_step_s = TIME_STEP_S

    def __init__(
        self, q0: Any = None, object_pose: FakePose | None = None, gain: float = 20.0
    ) -> None:
        self.q = np.array(q0 if q0 is not None else np.linspace(0.05, 0.13, 9), dtype=float)
        self.dq = np.zeros(9)
        self.object_pose = object_pose or FakePose()
        self.gain = gain
        self.t = -1
        self.torques: list[NDArray[np.float64]] = []
        self.closed = False

    @staticmethod
    def Action(torque: Any = None, position: Any = None) -> SimpleNamespace:
        return SimpleNamespace(torque=np.asarray(torque, dtype=float), position=position)

    def append_desired_action(self, action: Any) -> int:
        tau = np.asarray(action.torque, dtype=float)
        if (
            tau.shape != (9,)
            or not np.isfinite(tau).all()
            or np.abs(tau).max() > TORQUE_LIMIT_NM + 1e-12
        ):
            raise ValueError(f"FakePlatform: bad torque {tau.tolist()}")
        self.torques.append(tau.copy())
        self.dq = self.gain * tau
        self.q = self.q + self.time_step_s * self.dq
        self.t += 1
        return self.t

    def get_robot_observation(self, t: int) -> SimpleNamespace:
        return SimpleNamespace(position=self.q.copy(), velocity=self.dq.copy(), torque=np.zeros(9))

    def get_camera_observation(self, t: int) -> SimpleNamespace:
        pose = FakePose(
            np.array(self.object_pose.position), np.array(self.object_pose.orientation), t * 1e-3
        )
        return SimpleNamespace(object_pose=pose, filtered_object_pose=pose, timestamp=t * 1e-3)

    def get_true_object_pose(self) -> FakePose:
        return FakePose(np.array(self.object_pose.position), np.array(self.object_pose.orientation))

    def close(self) -> None:
        self.closed = True


def make_fake_context(platform: FakePlatform | None = None, seed: int = 0) -> Context:
    """A context with fake platform, kinematics and controller, and a simulation clock."""
    platform = platform or FakePlatform()
    context = Context(
        clock=SimulationClock(platform.time_step_s),
        platform=platform,
        kinematics=FakeKinematics(),
        controller=FakeController(),
        rng=np.random.default_rng(seed),
        time_step_s=platform.time_step_s,
    )
    context.robot_observation = platform.get_robot_observation(0)
    return context
