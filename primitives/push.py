"""``Push``: slide the cuboid towards the arena centre with one fingertip.

For a cuboid so close to the arena edge that no two fingers reach it (fingertip reach at table
height is small on the far side of each finger), one finger can still get behind it: the tip
comes down beside the side face that looks away from the centre, touches it at its centre (the
push goes through the centre of mass, so the cuboid slides rather than spins) and pushes along
that face's inward normal by ``distance_m``, then backs off and rises. The other fingers hold
still. The face is the one whose inward normal points most nearly at the centre; the finger is
the one with the least joint travel that reaches the start, the contact and the end of the push
by IK within the joint limits.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from bt_manip import FingertipTrajectory, Manifest, MotionLimits, Param, Primitive
from bt_manip.control.robot import EFFECTIVE_TIP_RADIUS_M
from bt_manip.manipulation import pick_finger, resting_pose
from bt_manip.primitives.params import APPROACH_HEIGHT_PARAM
from bt_manip.task import cuboid

CONTACT_HEIGHT_M = 0.003
"""Push contact height above the cuboid's centre [m] (tip centre at z = 13 mm)."""
STANDOFF_M = 0.02
"""The tip comes down this far out of the face [m]."""


class Push(Primitive):
    """Slide the cuboid on the table towards the centre with one fingertip."""

    manifest = Manifest(
        name="Push",
        summary="Slide the cuboid towards the arena centre with one fingertip.",
        params=(
            Param(
                "distance_m",
                float,
                "how far to push",
                default=0.06,
                units="m",
                bounds=(0.005, 0.15),
            ),
            Param(
                "speed_mps",
                float,
                "largest tip speed per axis",
                default=0.15,
                units="m/s",
                bounds=(0.01, 0.5),
            ),
            APPROACH_HEIGHT_PARAM,
        ),
        reads=("object_pose",),
        failure_reasons=("no_reachable_push", "object_not_seen"),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        self._trajectory: FingertipTrajectory | None = None

    def on_running(self) -> Status:
        now = self.now()
        if self._trajectory is not None:
            return Status.SUCCESS if self._trajectory.finished(now) else Status.RUNNING
        estimate = self.read("object_pose")
        if estimate is None:
            return self.fail("object_not_seen", "no object pose estimate yet")
        context = self._require_context()
        position, orientation = resting_pose(
            np.asarray(estimate.position), np.asarray(estimate.orientation)
        )
        inward, contact = _push_face(position, orientation)
        distance = self.params.distance_m
        tip_contact = contact - EFFECTIVE_TIP_RADIUS_M * inward
        standoff = tip_contact - STANDOFF_M * inward
        above = standoff.copy()
        above[2] = self.params.approach_height_m
        end = tip_contact + distance * inward
        q = np.asarray(context.robot_observation.position, dtype=float)
        tips = context.tip_positions()
        finger = pick_finger(context.kinematics, q, tips, (above, standoff, tip_contact, end))
        if finger is None:
            return self.fail(
                "no_reachable_push", f"no finger reaches behind the cuboid at {position.round(3)}"
            )
        backed = end - STANDOFF_M * inward
        raised = backed.copy()
        raised[2] = self.params.approach_height_m
        lifted = tips[finger].copy()
        lifted[2] = max(lifted[2], self.params.approach_height_m)
        waypoints = []
        for point in (lifted, above, standoff, tip_contact, end, backed, raised):
            rows = np.array(tips)
            rows[finger] = point
            waypoints.append(rows)
        speed = self.params.speed_mps
        self._trajectory = FingertipTrajectory(
            tips, waypoints, now, limits=MotionLimits(speed, 8.0 * speed, 120.0 * speed)
        )
        self.command(self._trajectory)
        self.feedback_message = f"pushing with finger {finger}"
        return Status.RUNNING


def _push_face(position: np.ndarray, orientation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inward normal (world) and contact point of the side face to push towards the centre."""
    rotation = cuboid.rotation_matrix(orientation)
    vertical_axis, _ = cuboid.vertical_short_axis(orientation)
    towards_centre = -position[:2] / max(float(np.linalg.norm(position[:2])), 1e-9)
    best = None
    for axis in {0, 1, 2} - {vertical_axis}:
        for sign in (1.0, -1.0):
            outward = sign * rotation[:, axis]
            score = float(np.dot(-outward[:2], towards_centre))  # inward normal vs centre
            if best is None or score > best[0]:
                best = (score, outward, cuboid.HALF_SIZE_M[axis])
    _, outward, half = best
    contact = position + half * outward
    contact[2] = position[2] + CONTACT_HEIGHT_M
    return -outward, contact
