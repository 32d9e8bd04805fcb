"""The real TriFingerPro through ``robot_fingers.TriFingerPlatformWithObjectFrontend``.

A thin adapter: :class:`RobotFingersPlatform` gives the frontend the interface the control loop
and the real-time runner use (``is_realtime``, ``time_step_s``, ``Action``, the frontend calls)
and translates two things:

* **Camera timestamps.** The tracker stamps a frame with the camera's wall-clock time [s]
  (``cameras[0].timestamp``; the real ``ObjectPose`` has no ``timestamp``). The estimator needs
  capture times on the platform's clock (index x 1 ms), so each frame's stamp is mapped with
  the robot's own timestamp of step ``t``: ``capture = t dt - (timestamp_ms(t) / 1000 -
  camera stamp)``.
* **No true pose.** There is no ``get_true_object_pose``, hence no in-run score.

robot_fingers and robot_interfaces ship with the robot's software (open-dynamic-robot-initiative,
built with colcon on the robot); they are imported only when this adapter is built.
Safety stays with the robot: its backend clips torques and enforces the joint limits, the
first-action timeout and the repetition watchdog; the control loop clips to 0.397 N m too.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_manip.control.robot import N_JOINTS, TORQUE_LIMIT_NM

MISSING = (
    "robot_fingers is not installed: it ships with the TriFinger robot's software "
    "(open-dynamic-robot-initiative/robot_fingers, built with colcon), not from PyPI"
)


def import_frontend_modules() -> tuple[Any, Any]:
    """``(robot_fingers, robot_interfaces)``, or a one-line ``ImportError`` naming their source."""
    try:
        return importlib.import_module("robot_fingers"), importlib.import_module("robot_interfaces")
    except ImportError:
        raise ImportError(MISSING) from None


@dataclass(frozen=True)
class TrackedPose:
    """The tracker's pose with a capture ``timestamp`` on the platform's clock [s]."""

    position: Any
    orientation: Any
    confidence: float
    timestamp: float


@dataclass(frozen=True)
class TrackedFrame:
    """A camera observation as the estimator reads it (``object_pose.timestamp`` in platform s)."""

    object_pose: TrackedPose
    filtered_object_pose: TrackedPose
    timestamp: float
    cameras: Any


class RobotFingersPlatform:
    """The robot behind the platform interface (real-time: its time runs on its own).

    Args:
        frontend: a ``TriFingerPlatformWithObjectFrontend`` (default: connect to the robot's
            backend) or a fake with the same calls (:mod:`bt_manip.testing.fake_frontend`).
        action_type: builds an action, ``action_type(torque=..., position=...)``; default
            ``robot_interfaces.trifinger.Action``.
    """

    is_realtime = True
    time_step_s = 0.001

    def __init__(self, frontend: Any = None, action_type: Any = None) -> None:
        if frontend is None or action_type is None:
            robot_fingers, robot_interfaces = import_frontend_modules()
            frontend = frontend or robot_fingers.TriFingerPlatformWithObjectFrontend()
            action_type = action_type or robot_interfaces.trifinger.Action
        self.frontend = frontend
        self._action_type = action_type

    def Action(self, torque: Any = None, position: Any = None) -> Any:  # noqa: N802 - frontend API
        """An action with (9,) finite torques clipped to +-0.397 N m [N m]; position unset."""
        tau = np.zeros(N_JOINTS) if torque is None else np.asarray(torque, dtype=float).reshape(-1)
        if tau.shape != (N_JOINTS,) or not np.isfinite(tau).all():
            raise ValueError(f"torque must be {N_JOINTS} finite numbers, got {tau.tolist()}")
        tau = np.clip(tau, -TORQUE_LIMIT_NM, TORQUE_LIMIT_NM)
        if position is None:
            return self._action_type(torque=tau)
        return self._action_type(torque=tau, position=np.asarray(position, dtype=float))

    def append_desired_action(self, action: Any) -> int:
        return int(self.frontend.append_desired_action(action))

    def get_robot_observation(self, t: int) -> Any:
        return self.frontend.get_robot_observation(t)

    def get_camera_observation(self, t: int) -> TrackedFrame:
        """The tracker's frame visible at ``t``, its stamp mapped onto the platform's clock."""
        frame = self.frontend.get_camera_observation(t)
        stamp = float(frame.cameras[0].timestamp)
        offset = float(self.frontend.get_timestamp_ms(t)) / 1000.0 - t * self.time_step_s
        capture = stamp - offset
        poses = [
            TrackedPose(
                np.asarray(pose.position, dtype=float),
                np.asarray(pose.orientation, dtype=float),
                float(getattr(pose, "confidence", 1.0)),
                capture,
            )
            for pose in (frame.object_pose, frame.filtered_object_pose)
        ]
        return TrackedFrame(poses[0], poses[1], capture, frame.cameras)

    def get_timestamp_ms(self, t: int) -> float:
        return float(self.frontend.get_timestamp_ms(t))

    def get_current_timeindex(self) -> int:
        return int(self.frontend.get_current_timeindex())

    def close(self) -> None:
        """Nothing to release: the robot's backend runs in its own process and stops itself."""
