"""``Grasp``: place the three fingertips on the cuboid and squeeze (placeholder).

Registered under the stock entry point ``Grasp``; until the primitives issue lands it FAILS with
reason ``not_implemented`` (never a fake success). The manifest is the contract the real
implementation keeps.
"""

from __future__ import annotations

from py_trees.common import Status

from bt_manip.manifest import Manifest, Param
from bt_manip.primitive import Primitive


class Grasp(Primitive):
    """Approach the cuboid from stand-off points and close a three-finger pinch."""

    manifest = Manifest(
        name="Grasp",
        summary="Approach the cuboid and close a three-fingertip pinch on its long side faces.",
        params=(
            Param(
                "normal_force_n",
                float,
                "squeeze force of the single finger",
                default=0.5,
                units="N",
                bounds=(0.05, 3.0),
            ),
            Param(
                "approach_offset_m",
                float,
                "stand-off distance out from each face",
                default=0.04,
                units="m",
                bounds=(0.01, 0.1),
            ),
            Param(
                "timeout_s",
                float,
                "give up after this much simulation time",
                default=8.0,
                units="s",
                bounds=(0.1, 60.0),
            ),
        ),
        reads=("object_pose",),
        writes=("grasp",),
        failure_reasons=("not_implemented", "no_feasible_grasp", "contact_not_reached"),
    )

    def on_running(self) -> Status:
        return self.fail("not_implemented", "Grasp is a placeholder until the primitives land")
