"""``LiftAndPresent`` and ``CuboidAbove``: a grasp-holding plugin primitive and a condition.

Written only against bt_manip's public API (``bt_manip`` and ``bt_manip.manipulation``), the way a
third-party package would: it takes the cuboid that stock ``Grasp`` holds (the blackboard key
``grasp``, a :class:`~bt_manip.manipulation.GraspState`), lifts it straight up to ``height_m``,
holds it there for ``hold_s`` and succeeds, still holding, so that the next primitive (stock
``Reposition``, say) carries it on from the air.

Compose it with ``Grasp(reach_offset_m=[0, 0, lift])`` so that the grasp Grasp picks reaches the
lifted pose and the carry from there (the tree ``lift_and_carry.yaml`` beside this module).
"""

from __future__ import annotations

import numpy as np

from bt_manip import Condition, Manifest, MotionLimits, ObjectPath, Param, Primitive, Status
from bt_manip.manipulation import GraspState, drop_message, grasp_miss


class LiftAndPresent(Primitive):
    """Lift the grasped cuboid to ``height_m``, hold it for ``hold_s``, succeed still holding."""

    manifest = Manifest(
        name="LiftAndPresent",
        summary="Lift the grasped cuboid straight up, hold it there a while, succeed holding.",
        params=(
            Param(
                "height_m",
                float,
                "height of the cuboid's centre to lift to, world z",
                default=0.08,
                units="m",
                bounds=(0.02, 0.15),
            ),
            Param(
                "speed_mps",
                float,
                "largest lift speed",
                default=0.1,
                units="m/s",
                bounds=(0.01, 0.3),
            ),
            Param(
                "hold_s",
                float,
                "hold this long at the top before succeeding",
                default=1.0,
                units="s",
                bounds=(0.0, 60.0),
            ),
            Param(
                "drop_distance_m",
                float,
                "estimate this far from the commanded pose counts as a drop",
                default=0.02,
                units="m",
                bounds=(0.005, 0.1),
            ),
        ),
        reads=("grasp", "object_pose"),
        writes=("grasp",),
        failure_reasons=("no_grasp", "object_dropped"),
        resources=("fingers",),
        version="0.1.0",
    )

    def on_start(self) -> None:
        """Plan the lift from the pose the fingers hold now."""
        self.state: GraspState | None = self.read("grasp")
        self.path: ObjectPath | None = None
        self.last_tick = self.now()
        if self.state is None:
            return
        now = self.now()
        position, orientation = self.state.commanded_pose(now)
        top = np.array([position[0], position[1], self.params.height_m])
        speed = self.params.speed_mps
        # A message to the control loop, which switches to the new path at its next step.
        self.path = self.state.command.follow_waypoints(
            now, [(top, orientation)], linear_limits=MotionLimits(speed, 8.0 * speed, 100.0 * speed)
        )
        self.command(self.state.command)

    def on_running(self) -> Status:
        """Watch for a drop, feed the camera back, succeed after the hold."""
        if self.state is None or self.path is None:
            return self.fail("no_grasp", "no grasp on the blackboard: run Grasp first")
        estimator = self.context.estimator
        dropped = drop_message(estimator, self.state, self.params.drop_distance_m)
        if dropped:
            self.write("grasp", None)
            return self.fail("object_dropped", dropped)
        now = self.now()
        dt, self.last_tick = now - self.last_tick, now
        if grasp_miss(estimator, self.state) is not None:  # a fresh estimate: close the loop
            self.state.command.correct(
                estimator.timestamp, estimator.position, estimator.orientation, dt
            )
        if now < self.path.end_time + self.params.hold_s:
            return Status.RUNNING
        return Status.SUCCESS


class CuboidAbove(Condition):
    """True while the cuboid's estimated centre is at least ``height_m`` above the table."""

    manifest = Manifest(
        name="CuboidAbove",
        summary="The estimated cuboid centre is at least height_m high (world z).",
        params=(
            Param(
                "height_m",
                float,
                "lowest accepted centre height, world z",
                default=0.07,
                units="m",
                bounds=(0.0, 0.3),
            ),
        ),
        reads=("object_pose",),
        failure_reasons=("too_low", "object_not_seen"),
        version="0.1.0",
    )

    def check(self) -> bool:
        """Compare the estimate's z with ``height_m``."""
        estimate = self.read("object_pose")
        if estimate is None:
            self.fail("object_not_seen", "no object pose estimate yet")
            return False
        z = float(estimate.position[2])
        if z < self.params.height_m:
            self.fail("too_low", f"centre at {z * 1000:.0f} mm < {self.params.height_m * 1000:.0f}")
            return False
        return True
