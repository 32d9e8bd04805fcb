"""The held grasp and how to judge it: what the blackboard key ``grasp`` holds.

:class:`GraspState` is written by Grasp when a pinch is closed and read by every primitive that
moves the grasped cuboid (Reposition, Rotate45, Release, and any plugin's). Its ``command`` is the
live :class:`~bt_manip.manipulation.held_object.HeldObjectCommand` that squeezes the cuboid; a
primitive moves the object by giving that command a new path (:meth:`HeldObjectCommand.follow`)
and commanding it again, never by building a second one.

Two rules every grasp-holding primitive shares live here too, so that a plugin needs no copy:

* **The stale-estimate rule** (:func:`estimate_is_stale`): an object estimate whose newest fused
  camera frame is older than :data:`STALE_ESTIMATE_S` judges nothing and corrects nothing.
* **The drop check** (:func:`grasp_miss`, :func:`drop_message`): the estimate is compared with
  the pose the fingers were commanded to hold *at the capture time of the camera frame*, so a
  carry in progress does not read as a miss.

Frames: world frame, metres; quaternions xyzw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bt_manip.control.motion import FingertipTrajectory, MotionLimits
from bt_manip.manipulation.grasp_geometry import PinchGrasp
from bt_manip.manipulation.held_object import HeldObjectCommand

Pose = tuple[NDArray[np.float64], NDArray[np.float64]]
"""(position (3,) [m], orientation (4,) xyzw), world frame."""

STALE_ESTIMATE_S = 0.25
"""An estimate older than this [s] is not used to judge or correct a grasp: the camera delay
(0.09 s) plus one frame period (0.1 s) plus margin, i.e. frames are being gated out."""

DEFAULT_DROP_DISTANCE_M = 0.02
"""An estimate this far [m] from the commanded pose counts as a drop (the stock primitives'
``drop_distance_m`` default)."""

RELEASE_LIMITS = MotionLimits(max_velocity=0.4, max_acceleration=4.0, max_jerk=60.0)
"""Fingertip limits of a release (:meth:`GraspState.release_trajectory`)."""


@dataclass
class GraspState:
    """A held grasp: the value of the blackboard key ``grasp`` (``None`` when nothing is held).

    Attributes:
        grasp: the contacts, object frame (which fingers touch which face).
        command: the live fingertip command that holds and carries the object; it stays the
            context's command after Grasp succeeds, so the squeeze never stops between
            primitives.
    """

    grasp: PinchGrasp
    command: HeldObjectCommand

    def commanded_pose(self, t: float) -> Pose:
        """Object pose the fingers are commanded to hold at simulation time ``t`` [s]:
        (position (3,) [m], orientation (4,) xyzw), world frame."""
        return self.command.commanded_pose(t)

    def release_trajectory(
        self,
        tips: NDArray[np.float64],
        now: float,
        distance_m: float,
        height_m: float,
    ) -> FingertipTrajectory:
        """Fingertip trajectory that lets go: back away from the faces, then rise.

        Args:
            tips: (3, 3) current fingertip positions, world frame [m] (``context.tip_positions()``).
            now: start time [s].
            distance_m: how far each touching tip backs away along its face's outward normal [m].
            height_m: the height all tips rise to afterwards [m] (world z).
        """
        tips = np.asarray(tips, dtype=float)
        position, orientation = self.commanded_pose(now)
        _, normals = self.grasp.contacts_world(position, orientation)
        backed = np.array(tips)
        for finger in self.grasp.active_fingers:
            backed[finger] -= distance_m * normals[finger]
        raised = backed.copy()
        raised[:, 2] = np.maximum(raised[:, 2], height_m)
        return FingertipTrajectory(tips, [backed, raised], now, limits=RELEASE_LIMITS)


def estimate_is_stale(estimator: Any) -> bool:
    """True when the estimate's newest fused camera frame is older than :data:`STALE_ESTIMATE_S`.

    Frames are gated out while the filter disagrees with them (a real drop, until the filter
    re-acquires; or a prediction gone wrong). Judging the grasp on the last fused frame would then
    compare an old estimate with the commanded pose, and the camera outer loop would integrate
    the same old error again at every tick. The verdict of the last fresh frame stands instead.

    Args:
        estimator: the context's estimator (``has_estimate``, ``age_s``), or ``None``.
    """
    if estimator is None or not estimator.has_estimate:
        return False
    return float(getattr(estimator, "age_s", 0.0)) > STALE_ESTIMATE_S


def grasp_miss(estimator: Any, state: GraspState) -> float | None:
    """Distance [m] between the object estimate and the pose the fingers were commanded to hold.

    The commanded pose is taken at the capture time of the camera frame behind the estimate.

    Args:
        estimator: the context's estimator (``has_estimate``, ``age_s``, ``timestamp`` [s],
            ``position`` (3,) world [m]), or ``None``.
        state: the held grasp.

    Returns:
        The distance, or ``None`` before the first estimate and while it is stale: then there is
        nothing to judge.
    """
    if estimator is None or not estimator.has_estimate or estimate_is_stale(estimator):
        return None
    commanded, _ = state.commanded_pose(estimator.timestamp)
    return float(np.linalg.norm(np.asarray(estimator.position) - commanded))


def drop_message(
    estimator: Any, state: GraspState, drop_distance_m: float = DEFAULT_DROP_DISTANCE_M
) -> str:
    """Why the grasp counts as dropped, or ``""`` while it holds (or cannot be judged).

    Args:
        estimator: the context's estimator (see :func:`grasp_miss`).
        state: the held grasp.
        drop_distance_m: a miss larger than this is a drop [m].
    """
    miss = grasp_miss(estimator, state)
    if miss is not None and miss > drop_distance_m:
        return f"estimate {miss * 1000:.0f} mm from the commanded pose"
    return ""
