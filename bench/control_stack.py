"""Benchmark of the 1 kHz control stack (a benchmark, not a test).

Prints one JSON line. All numbers come from this run, on this machine:

* ``physics_step_us``: mean wall time of one bare simulator step, ``CuboidPlatform``
  ``append_desired_action`` + ``get_robot_observation`` with a fixed torque action (no control).
* ``controller_tick_us``: mean wall time per 1 kHz tick of kinematics + impedance
  (``ImpedanceController.torques``) plus the contact-force QP amortised over the ticks (the
  ``HeldObjectCommand`` re-solves it every ``force_period_s``), measured while holding the cuboid.
  Target: ``controller_tick_us <= 0.15 * physics_step_us`` (``controller_ratio``).
* ``qp_solve_us``: median ProxSuite update + solve time of those allocations;
  ``qp_allocate_us`` the median of the whole ``allocate`` call (matrix building included).
* ``ruckig_plan_us``: median ``bt_manip.motion.FingertipTrajectory.plan_time_us`` of one
  time-synchronised three-fingertip plan from a moving state to a rest target (a replan);
  ``approach_plan_us``: the full lift/over/stand-off/contact approach (3 segments) of the hold run.
* ``tracking_rms_mm`` / ``tracking_max_mm``: three fingertips move 8 cm in free space along a
  Ruckig trajectory (0.5 m/s, 5 m/s^2, 50 m/s^3); error of the tips against the setpoint while
  moving (RMS) and over the move plus 0.1 s (max).
* ``hold_drift_mm``: the three fingertips pinch the cuboid (planner from
  ``bt_manip.grasp_geometry``), lift it 5 cm with QP forces (``bt_manip.grasp_control``) and hold
  it 10 s; the largest distance of the true object centre from where it was when the hold began.
  ``hold_dropped`` says whether it fell (object below 2 cm). Parts whose modules are missing are
  reported as ``null`` with the reason in ``missing``.

Run: ``python bench/control_stack.py`` (about 20 s). ``--quick`` shortens the hold to 2 s;
``--ablation`` adds ``tracking_*_{plain,damping_only,inertia_only,with_bias}`` for the
controller with its feed-forward terms switched off or on one at a time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from bt_manip.impedance import ImpedanceController
from bt_manip.kinematics import TriFingerKinematics
from bt_manip.motion import FingertipTrajectory, MotionLimits
from bt_manip.platform import CuboidPlatform

DT = 0.001
LIMITS = MotionLimits(max_velocity=0.5, max_acceleration=5.0, max_jerk=50.0)
APPROACH_LIMITS = MotionLimits(max_velocity=0.2, max_acceleration=2.0, max_jerk=20.0)


def _plan_1d(start: float, goal: float) -> Trajectory:
    """Rest-to-rest 1-DoF Ruckig trajectory for the object height (lift)."""
    otg, inp, trajectory = Ruckig(1), InputParameter(1), Trajectory(1)
    inp.current_position, inp.target_position = [start], [goal]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [0.1], [1.0], [10.0]
    if otg.calculate(inp, trajectory) != Result.Working:
        raise RuntimeError("Ruckig failed to plan the lift")
    return trajectory


def measure_physics_step(kinematics: TriFingerKinematics, steps: int = 3000) -> float:
    with CuboidPlatform() as platform:
        action = platform.Action(torque=kinematics.gravity_torques(kinematics.DEFAULT_Q))
        t = platform.append_desired_action(action)
        begin = time.perf_counter()
        for _ in range(steps):
            t = platform.append_desired_action(action)
            platform.get_robot_observation(t)
        return (time.perf_counter() - begin) / steps * 1e6


def measure_tracking(
    kinematics: TriFingerKinematics, controller: ImpedanceController | None = None
) -> dict[str, float]:
    if controller is None:
        controller = ImpedanceController(kinematics)
    angles = np.deg2rad([0.0, -120.0, -240.0])
    moves = np.array([[-0.08 * np.cos(a), -0.08 * np.sin(a), 0.0] for a in angles])
    with CuboidPlatform() as platform:
        q, dq = kinematics.DEFAULT_Q.copy(), np.zeros(9)
        start = kinematics.tip_positions(q)
        command = FingertipTrajectory(start, [start + moves], 0.0, limits=LIMITS)
        n_moving = int(command.duration / DT)
        errors = []
        for k in range(n_moving + 100):
            torque = controller.torques(q, dq, command.setpoint(k * DT))
            t = platform.append_desired_action(platform.Action(torque=torque))
            observation = platform.get_robot_observation(t + 1)
            q, dq = observation.position, observation.velocity
            target = command.setpoint((k + 1) * DT).position
            errors.append(np.linalg.norm(kinematics.tip_positions(q) - target, axis=1))
    errors_mm = np.array(errors) * 1e3
    return {
        "tracking_rms_mm": float(np.sqrt(np.mean(errors_mm[:n_moving] ** 2))),
        "tracking_max_mm": float(errors_mm.max()),
    }


def measure_ruckig(kinematics: TriFingerKinematics, problems: int = 200) -> float:
    rng = np.random.default_rng(0)
    times = []
    for _ in range(problems):
        start = kinematics.tip_positions(
            rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER)
        )
        goal = kinematics.tip_positions(rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER))
        velocity = rng.uniform(-0.1, 0.1, (3, 3))
        plan = FingertipTrajectory(start, [goal], limits=APPROACH_LIMITS, start_velocity=velocity)
        times.append(plan.plan_time_us)
    return float(np.median(times))


def measure_hold(kinematics: TriFingerKinematics, hold_s: float) -> dict[str, object]:
    """Pinch, lift 5 cm, hold: drift, QP and controller timings."""
    try:
        from bt_manip.forces import ContactForceAllocator
        from bt_manip.grasp_control import HeldObjectCommand, StaticObjectState
        from bt_manip.grasp_geometry import GraspConfig, GraspPlanner
    except ImportError as error:  # modules not written yet
        return {"missing": f"hold scenario: {error}"}

    controller = ImpedanceController(kinematics)
    grasp_config = GraspConfig()
    with CuboidPlatform() as platform:
        q, dq = kinematics.DEFAULT_Q.copy(), np.zeros(9)
        pose = platform.get_true_object_pose()
        position, orientation = np.array(pose.position), np.array(pose.orientation)
        candidate, report = GraspPlanner(kinematics, grasp_config).plan(position, orientation, q)
        if candidate is None:
            return {"missing": f"no grasp found: {report.summary()}"}
        grasp = candidate.grasp
        contact = grasp.tip_centres_world(position, orientation)
        standoff = grasp.tip_centres_world(
            position, orientation, standoff_m=grasp_config.standoff_m
        )
        over = standoff.copy()
        over[:, 2] = grasp_config.approach_height_m
        start = kinematics.tip_positions(q)
        approach = FingertipTrajectory(
            start, [over, standoff, contact], 0.0, limits=APPROACH_LIMITS
        )
        approach_plan_us = approach.plan_time_us

        lift_start = approach.duration + 0.3  # squeeze 0.3 s on the table first
        lift = _plan_1d(position[2], position[2] + 0.05)

        def reference(t: float) -> StaticObjectState:
            p, v, a = lift.at_time(min(max(t - lift_start, 0.0), lift.duration))
            return StaticObjectState(
                position=np.array([position[0], position[1], p[0]]),
                orientation=orientation,
                linear_velocity=np.array([0.0, 0.0, v[0]]),
                linear_acceleration=np.array([0.0, 0.0, a[0]]),
            )

        allocations = []
        allocator = ContactForceAllocator()
        original_allocate = allocator.allocate

        def recording_allocate(*args, **kwargs):
            allocation = original_allocate(*args, **kwargs)
            allocations.append(allocation)
            return allocation

        allocator.allocate = recording_allocate  # type: ignore[method-assign]
        held = HeldObjectCommand(grasp, reference, allocator)
        hold_start = lift_start + lift.duration + 0.5
        end = hold_start + hold_s
        n_steps = int(round(end / DT))
        torque_us, setpoint_us, qp_us_per_tick = [], [], []
        hold_positions = []
        for k in range(n_steps):
            now = k * DT
            command = approach if now < approach.duration else held
            n_before = len(allocations)
            begin = time.perf_counter()
            setpoint = command.setpoint(now)
            middle = time.perf_counter()
            torque = controller.torques(q, dq, setpoint)
            finish = time.perf_counter()
            if now >= lift_start:  # measured with contact forces and the QP running
                setpoint_us.append((middle - begin) * 1e6)
                torque_us.append((finish - middle) * 1e6)
                qp_us_per_tick.append(sum(a.total_time_us for a in allocations[n_before:]))
            t = platform.append_desired_action(platform.Action(torque=torque))
            observation = platform.get_robot_observation(t + 1)
            q, dq = observation.position, observation.velocity
            if now >= hold_start:
                hold_positions.append(np.array(platform.get_true_object_pose().position))
        hold_positions = np.array(hold_positions)
        drift = np.linalg.norm(hold_positions - hold_positions[0], axis=1).max()
        hold_allocations = allocations
        return {
            "hold_drift_mm": float(drift * 1e3),
            "hold_lift_mm": float((hold_positions[0][2] - position[2]) * 1e3),
            "hold_dropped": bool(hold_positions[:, 2].min() < 0.02),
            "hold_s": hold_s,
            "qp_solve_us": float(np.median([a.solve_time_us for a in hold_allocations])),
            "qp_allocate_us": float(np.median([a.total_time_us for a in hold_allocations])),
            "qp_infeasible": int(sum(not a.feasible for a in hold_allocations)),
            "qp_period_ms": held.force_period_s * 1e3,
            "impedance_us": float(np.mean(torque_us)),
            "qp_amortised_us": float(np.mean(qp_us_per_tick)),
            "setpoint_us": float(np.mean(setpoint_us)),
            "approach_plan_us": float(approach_plan_us),
        }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="hold 2 s instead of 10 s")
    parser.add_argument(
        "--ablation",
        action="store_true",
        help="also track with the feed-forward terms switched off/on one by one",
    )
    args = parser.parse_args(argv)
    kinematics = TriFingerKinematics()
    result: dict[str, object] = {"physics_step_us": measure_physics_step(kinematics)}
    result.update(measure_tracking(kinematics))
    if args.ablation:
        variants = {
            "plain": {"joint_damping_feedforward": None, "inertia_feedforward": False},
            "damping_only": {"inertia_feedforward": False},
            "inertia_only": {"joint_damping_feedforward": None},
            "with_bias": {"acceleration_bias": True},
        }
        for name, options in variants.items():
            numbers = measure_tracking(kinematics, ImpedanceController(kinematics, **options))
            for key, value in numbers.items():
                result[f"{key}_{name}"] = value
    result["ruckig_plan_us"] = measure_ruckig(kinematics)
    hold = measure_hold(kinematics, 2.0 if args.quick else 10.0)
    result.update(hold)
    tick = hold["impedance_us"] + hold["qp_amortised_us"] if "impedance_us" in hold else None
    result["controller_tick_us"] = tick
    if tick is not None:
        result["controller_ratio"] = tick / result["physics_step_us"]
        result["controller_target_met"] = tick <= 0.15 * result["physics_step_us"]
    for key in ("hold_drift_mm", "qp_solve_us"):
        result.setdefault(key, None)
    print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in result.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
