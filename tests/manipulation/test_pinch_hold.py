"""Integration: the stock tree pinches the cuboid, lifts it 5 cm and holds it 10 s.

:func:`bt_manip.testing.pinch_hold.pinch_lift_hold` runs the product in the real simulator
(headless): stock ``Grasp`` (camera pose at 10 Hz with 90 ms delay -> estimator -> grasp planner
-> Ruckig approach -> ProxSuite contact forces -> impedance control) then stock
``Reposition(hold: true)`` to a goal 5 cm above, built by the framework and run by the
``Runner``. The true pose only scores the run, from a step hook.

Poses form a fixed grid, not a hand-picked set: 3 positions (the arena centre and two points
6 cm out, on opposite sides) times 5 yaws 72 degrees apart. The cuboid looks the same after a
half turn, so those yaws are 0, 72, 144, 36 and 108 degrees modulo 180: evenly 36 degrees apart
over all distinct orientations. Each case simulates 13.5 s (up to 3 s for grasp and lift, 0.5 s
settling, the 10 s hold). ``pytest -s`` prints each case's measured numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.rotations import axis_angle_quaternion
from bt_manip.task import cuboid
from bt_manip.testing.pinch_hold import PHASES, pinch_lift_hold

LIFT_M = 0.05
HOLD_S = 10.0
MAX_DRIFT_MM = 3.0
LIFT_TOLERANCE_MM = 3.0

POSITIONS_XY = (
    (0.0, 0.0),
    (0.06 * math.cos(math.radians(45.0)), 0.06 * math.sin(math.radians(45.0))),
    (0.06 * math.cos(math.radians(225.0)), 0.06 * math.sin(math.radians(225.0))),
)
YAWS_DEG = (0.0, 72.0, 144.0, 216.0, 288.0)


def _case_id(xy: tuple[float, float], yaw: float) -> str:
    return f"x{xy[0] * 100:+.1f}cm_y{xy[1] * 100:+.1f}cm_yaw{yaw:.0f}"


CASES = [pytest.param((xy, yaw), id=_case_id(xy, yaw)) for xy in POSITIONS_XY for yaw in YAWS_DEG]


@pytest.mark.parametrize("case", CASES)
def test_pinch_lift_5cm_and_hold_10s(case: tuple[tuple[float, float], float]) -> None:
    (x, y), yaw_deg = case
    pose = move_cuboid.Pose(
        position=np.array([x, y, cuboid.RESTING_HEIGHT_M]),
        orientation=axis_angle_quaternion([0.0, 0.0, 1.0], math.radians(yaw_deg)),
    )
    report = pinch_lift_hold(pose, lift_m=LIFT_M, hold_s=HOLD_S)
    summary = report.summary()
    print(f"{_case_id((x, y), yaw_deg)}: {summary}")

    assert report.grasped, summary
    assert report.tree_status == "RUNNING" and not report.error, summary  # Reposition holds
    assert not report.dropped, summary
    assert list(report.phase_start_s) == list(PHASES), summary
    assert report.hold_measured_s >= HOLD_S - 0.002, summary
    assert report.drift_mm < MAX_DRIFT_MM, summary
    lifted_mm = (report.final_height_m - report.initial_position[2]) * 1e3
    assert abs(lifted_mm - LIFT_M * 1e3) < LIFT_TOLERANCE_MM, (
        f"lifted {lifted_mm:.2f} mm; {summary}"
    )
    # A pinch by the fingertips: at every hold step each finger pressed the cuboid (pybullet
    # contact normal force > 0) and no other finger link touched it.
    assert report.hold_contact_lost_ticks == 0, summary
    assert np.all(report.hold_min_contact_force_n > 0.0), summary
    assert report.hold_other_link_contact_ticks == 0, summary
    # The QP met the object's wrench inside the friction pyramids at every hold allocation.
    assert report.allocations["hold"] > 0, summary
    assert report.infeasible_allocations["hold"] == 0, summary
    assert report.hold_allocations_feasible, summary
    # Torques within the TriFingerPro limit, and the controller never had to clip while holding.
    assert report.max_abs_torque_nm <= TriFingerKinematics.TORQUE_LIMIT, summary
    assert report.hold_saturated_ticks == 0, summary


def test_scenario_rejects_bad_arguments() -> None:
    pose = move_cuboid.Pose(position=np.array([0.0, 0.0, 0.01]), orientation=np.array([0, 0, 0, 1]))
    with pytest.raises(ValueError, match="lift_m"):
        pinch_lift_hold(pose, lift_m=-0.01)
    with pytest.raises(ValueError, match="hold_s"):
        pinch_lift_hold(pose, hold_s=-1.0)
    with pytest.raises(ValueError, match="initial_pose"):
        pinch_lift_hold(move_cuboid.Pose(position=np.zeros(2), orientation=np.array([0, 0, 0, 1])))


def test_a_cuboid_out_of_reach_reports_grasps_failure_without_measurements() -> None:
    """17 cm out no three-finger pinch reaches: Grasp fails, the tree fails, nothing was held."""
    pose = move_cuboid.Pose(
        position=np.array([0.17, 0.0, cuboid.RESTING_HEIGHT_M]), orientation=np.array([0, 0, 0, 1])
    )
    report = pinch_lift_hold(pose, hold_s=0.0, settle_s=0.0, before_hold_s=0.3)
    assert not report.grasped and not report.held
    assert report.grasp_message.startswith("FAILURE no_feasible_grasp"), report.grasp_message
    assert report.tree_status == "FAILURE" and not report.error
    assert report.single_finger == -1 and math.isnan(report.drift_mm)
    assert sum(report.allocations.values()) == 0 and report.hold_measured_s == 0.0
    assert list(report.phase_start_s) == ["approach"]
