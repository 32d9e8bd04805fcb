"""``Reposition``: carry the grasped cuboid to a target pose (placeholder).

Registered under the stock entry point ``Reposition``; FAILS with reason ``not_implemented``
until the primitives issue lands.
"""

from __future__ import annotations

from py_trees.common import Status

from bt_manip.manifest import Manifest, Param
from bt_manip.primitive import Primitive


class Reposition(Primitive):
    """Move the grasped cuboid to ``target`` and, with ``hold``, keep it there."""

    manifest = Manifest(
        name="Reposition",
        summary="Carry the grasped cuboid to the target pose; with hold, keep it there.",
        params=(
            Param("target", str, "target pose, a blackboard reference", default="{goal_pose}"),
            Param(
                "hold",
                bool,
                "stay RUNNING, holding at the target, instead of succeeding",
                default=True,
            ),
            Param("speed_mps", float, "carry speed", default=0.1, units="m/s", bounds=(0.005, 0.5)),
            Param(
                "position_tolerance_m",
                float,
                "success when this close",
                default=0.002,
                units="m",
                bounds=(0.0001, 0.05),
            ),
        ),
        reads=("object_pose", "grasp"),
        failure_reasons=("not_implemented", "no_grasp", "object_dropped", "unreachable"),
    )

    def on_running(self) -> Status:
        return self.fail("not_implemented", "Reposition is a placeholder until the primitives land")
