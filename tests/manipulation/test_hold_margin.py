"""A pinch that needs a joint on its limit does not count where the cuboid is held.

The impedance controller never pushes a joint further into its guard band
(``JOINT_LIMIT_GUARD_RAD``), so such a tip cannot press on its face: carried that way the
cuboid fell in every attempt (docs/primitives.md). The planner asks held poses for
``GraspPlanner.HOLD_JOINT_MARGIN_RAD`` inside the limits.
"""

from __future__ import annotations

import numpy as np
import pytest
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.manipulation import GraspConfig, GraspPlanner
from bt_manip.manipulation.carry import carry_orientations, plan_carry

# The goal of level-4 evaluation episode seed 533844059 (`bt-manip eval --seed 20261221`):
# 13.1 cm out, 5.7 cm high. With the pair 3 cm out, IK reaches the contacts at 4 of the 8 rolls,
# each with finger 0's middle joint exactly on its lower limit (0 rad).
LIMIT_GOAL = move_cuboid.Pose(
    np.array([0.01617353, -0.13010489, 0.05710238]),
    np.array([-0.69282980, 0.23811310, -0.51105559, -0.44956780]),
)


@pytest.fixture(scope="module")
def wide() -> GraspPlanner:
    return GraspPlanner(TriFingerKinematics()).with_config(GraspConfig(pair_offset_m=0.03))


def _holdable_rolls(planner: GraspPlanner) -> int:
    q0 = np.array(TriFingerKinematics.DEFAULT_Q, dtype=float)
    rolls = carry_orientations(LIMIT_GOAL.orientation, LIMIT_GOAL.orientation, 4)
    return sum(planner.holds(LIMIT_GOAL.position, o, q0) for o in rolls)


def test_a_pinch_on_a_joint_limit_holds_nothing(
    wide: GraspPlanner, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert _holdable_rolls(wide) == 0
    monkeypatch.setattr(GraspPlanner, "HOLD_JOINT_MARGIN_RAD", 0.0)
    assert _holdable_rolls(wide) == 4  # reachable, only on the limit


def test_a_carry_to_it_is_refused_for_the_limit(
    wide: GraspPlanner, monkeypatch: pytest.MonkeyPatch
) -> None:
    """From the table 6 cm out on the goal's side, the long axis on the goal's table projection,
    the carry is found only when a joint may sit on its limit; refused, the report says why."""
    q0 = np.array(TriFingerKinematics.DEFAULT_Q, dtype=float)
    start = (np.array([0.0, -0.06, 0.01]), np.array([0.0, 0.0, -0.87218175, -0.48918196]))
    plan = plan_carry(wide, start, q0, LIMIT_GOAL, 4, "three")
    assert not plan.found
    assert plan.report.rejected.get("carry pose at a joint limit", 0) > 0, plan.report.rejected
    monkeypatch.setattr(GraspPlanner, "HOLD_JOINT_MARGIN_RAD", 0.0)
    assert plan_carry(wide, start, q0, LIMIT_GOAL, 4, "three").found
