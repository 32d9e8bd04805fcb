"""``Release``: let go of the grasped cuboid and move the fingertips clear of it.

The touching tips back away from their faces by ``release_distance_m`` (along the outward
normals, so they do not drag the cuboid), then all tips rise to ``retreat_height_m``. Succeeds when
the motion is done; the blackboard ``grasp`` is cleared at the start, since from then on nothing
holds the object.
"""

from __future__ import annotations

from py_trees.common import Status

from bt_manip import FingertipTrajectory, Manifest, Primitive
from bt_manip.primitives.params import RELEASE_PARAMS


class Release(Primitive):
    """Let go of the cuboid: back the tips away from the faces and raise them."""

    manifest = Manifest(
        name="Release",
        summary="Let go of the grasped cuboid: back the tips off the faces, then raise them.",
        params=RELEASE_PARAMS,
        reads=("grasp",),
        writes=("grasp",),
        failure_reasons=("no_grasp",),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        self._trajectory: FingertipTrajectory | None = None

    def on_running(self) -> Status:
        now = self.now()
        if self._trajectory is None:
            state = self.read("grasp")
            if state is None:
                return self.fail("no_grasp", "nothing to release")
            self._trajectory = state.release_trajectory(
                self._require_context().tip_positions(),
                now,
                self.params.release_distance_m,
                self.params.retreat_height_m,
            )
            self.command(self._trajectory)
            self.write("grasp", None)
        return Status.SUCCESS if self._trajectory.finished(now) else Status.RUNNING
