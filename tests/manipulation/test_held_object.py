"""HeldObjectCommand's two sides: the tick side posts messages, the control side applies them."""

from __future__ import annotations

import numpy as np
import pytest

from bt_manip import MotionLimits, ObjectPath, ObjectState
from bt_manip.control.forces import ContactForceAllocator
from bt_manip.manipulation import HeldObjectCommand
from bt_manip.manipulation.grasp_geometry import pinch_grasps

FLAT = np.array([0.0, 0.0, 0.0, 1.0])
START = np.array([0.0, 0.0, 0.01])


def held_at_rest() -> HeldObjectCommand:
    rest = ObjectState.at_rest(START, FLAT)
    return HeldObjectCommand(pinch_grasps(FLAT)[0], lambda _t: rest, ContactForceAllocator())


def test_follow_takes_effect_at_the_next_setpoint_never_before():
    held = held_at_rest()
    before = held.setpoint(0.0).position.copy()
    path = ObjectPath(0.0, (START, FLAT), [(START + [0.0, 0.0, 0.05], FLAT)])
    held.follow(path)
    assert held.pending_messages == 1
    assert held.reference is not path  # the control side still follows the old reference
    assert held.commanded_pose(path.end_time)[0][2] == pytest.approx(START[2])
    after = held.setpoint(path.end_time)  # the control side applies the message first
    assert held.pending_messages == 0 and held.reference is path
    assert np.allclose(after.position - before, [0.0, 0.0, 0.05], atol=1e-9)


def test_follow_waypoints_continues_a_path_posted_in_the_same_tick():
    held = held_at_rest()
    first = held.follow_waypoints(0.0, [(START + [0.0, 0.0, 0.03], FLAT)])
    # posted in the same tick, before any control step: starts where the first path is at t
    second = held.follow_waypoints(first.end_time, [(START + [0.05, 0.0, 0.03], FLAT)])
    held.setpoint(first.end_time)
    assert held.reference is second
    assert np.allclose(second(first.end_time).position, START + [0.0, 0.0, 0.03], atol=1e-9)
    slow = held.follow_waypoints(
        0.0, [(START + [0.05, 0.0, 0.03], FLAT)], MotionLimits(0.01, 1, 10)
    )
    assert slow.end_time > 2 * second.end_time - 2 * first.end_time  # the limits are used


def test_a_correction_is_applied_by_the_control_side_in_order():
    held = held_at_rest()
    held.correct(0.0, START + [0.001, 0.0, 0.0], FLAT, 0.1)
    assert held.pending_messages == 1 and not held.position_offset.any()
    held.setpoint(0.1)
    # observed 1 mm too far in +x: the commanded pose moves back, at position_rate * dt
    expected = -held.feedback.position_rate * 0.1 * 0.001
    assert held.position_offset[0] == pytest.approx(expected)


def test_follow_refuses_what_is_not_a_reference():
    with pytest.raises(TypeError, match="follow"):
        held_at_rest().follow("up")  # type: ignore[arg-type]


def _carrying() -> HeldObjectCommand:
    """A held cuboid on a lift-and-turn path (so the QP's wrench changes along it)."""
    held = held_at_rest()
    turned = np.array([0.0, 0.0, np.sin(0.4), np.cos(0.4)])
    held.follow(ObjectPath(0.0, (START, FLAT), [(START + [0.02, 0.0, 0.04], turned)]))
    return held


def _counting_solves(held: HeldObjectCommand) -> list[float]:
    calls: list[float] = []
    allocate = held.allocator.allocate

    def counted(*args, **kwargs):
        calls.append(1.0)
        return allocate(*args, **kwargs)

    held.allocator.allocate = counted  # type: ignore[method-assign]
    return calls


def test_prepare_solves_the_due_qp_and_the_setpoint_equals_one_without_it():
    """prepare(t) does the QP the setpoint at t would do: the setpoints are bit-equal to an
    unprepared twin's, and none of the prepared setpoints solves a QP itself."""
    prepared, plain = _carrying(), _carrying()
    solves = _counting_solves(prepared)
    dt = 0.001
    for step in range(40):
        t = step * dt
        prepared.prepare(t)
        solved_in_prepare = len(solves)
        a, b = prepared.setpoint(t), plain.setpoint(t)
        assert len(solves) == solved_in_prepare, f"the setpoint at step {step} solved a QP"
        for name in ("position", "velocity", "force", "acceleration"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert len(solves) == 10  # every force_period_s (4 ms) of the 40 ms
    assert prepared.pending_messages == 0


def test_prepare_applies_the_posted_messages():
    held = held_at_rest()
    held.correct(0.0, START + [0.001, 0.0, 0.0], FLAT, 0.1)
    held.prepare(0.1)
    assert held.pending_messages == 0 and held.position_offset[0] < 0.0
