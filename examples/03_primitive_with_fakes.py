"""Example 3: write a primitive and test it with the fakes, without the simulator.

``Tap`` lowers every fingertip by ``depth_m`` and raises it again (a fingertip trajectory on
simulation time). The test builds a one-node tree on ``bt_manip.testing``'s fake platform, runs
it for a second of simulation time, and checks what the fake controller was asked to track.

Run::

    python examples/03_primitive_with_fakes.py
"""

from __future__ import annotations

import numpy as np

from bt_manip import (
    FingertipTrajectory,
    Manifest,
    MotionLimits,
    Param,
    Primitive,
    Registry,
    Status,
    build,
)
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.spec import P, tree
from bt_manip.testing.fakes import FakePose, make_fake_context


class Tap(Primitive):
    """Lower every fingertip by depth_m and raise it again, then succeed."""

    manifest = Manifest(
        name="Tap",
        summary="Lower the fingertips and raise them again.",
        params=(Param("depth_m", float, "how far down", units="m", bounds=(0.0, 0.05)),),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        tips = self.context.tip_positions()
        down = tips - np.array([0.0, 0.0, self.params.depth_m])
        self.path = FingertipTrajectory(
            tips, [down, tips], self.now(), limits=MotionLimits(0.1, 1.0, 10.0)
        )
        self.command(self.path)

    def on_running(self) -> Status:
        return Status.SUCCESS if self.path.finished(self.now()) else Status.RUNNING


def test_tap() -> float:
    """Run Tap on the fakes; return the deepest commanded tip height change [m]."""
    registry = Registry()
    registry.register(Tap)
    context = make_fake_context()
    start = context.tip_positions()
    built = build(tree("tap", P.Tap(depth_m=0.01)), registry, context)
    result = Runner(built, goal_pose=FakePose(), level=1, config=RunnerConfig(duration_s=1.0)).run()
    assert result.error is None and result.tree_status == "SUCCESS", result
    heights = np.array([setpoint.position[:, 2] for setpoint in context.controller.setpoints])
    deepest = float((start[:, 2] - heights).max())
    assert abs(deepest - 0.01) < 1e-6, deepest  # went exactly depth_m down ...
    assert np.allclose(heights[-1], start[:, 2])  # ... and back up
    return deepest


if __name__ == "__main__":
    print(f"Tap went {test_tap() * 1000:.2f} mm down and back: ok")
