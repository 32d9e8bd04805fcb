"""Benchmark of the 1 kHz control stack (a benchmark, not a test).

Prints one JSON line. All numbers come from this run, on this machine:

* ``physics_step_us``: mean wall time of one bare simulator step, ``CuboidPlatform``
  ``append_desired_action`` + ``get_robot_observation`` with a fixed torque action (no control).
* ``controller_tick_us``: mean wall time per 1 kHz tick of kinematics + impedance
  (``ImpedanceController.torques``) plus the contact-force QP amortised over the ticks (the
  ``HeldObjectCommand`` re-solves it every ``force_period_s``), measured while the stock tree
  holds the cuboid (squeeze, lift and hold of the hold run below).
  Target: ``controller_tick_us <= 0.15 * physics_step_us`` (``controller_ratio``).
  ``command_tick_us`` adds the rest of sampling the ``HeldObjectCommand`` (reference, grasp map;
  ``setpoint_us`` is that sampling with the QP included): the whole per-tick cost of the stack.
* ``qp_solve_us``: median ProxSuite update + solve time of those allocations;
  ``qp_allocate_us`` the median of the whole ``allocate`` call (matrix building included).
* ``ruckig_plan_us``: median ``bt_manip.control.motion.FingertipTrajectory.plan_time_us`` of one
  time-synchronised three-fingertip plan from a moving state to a rest target (a replan);
  ``approach_plan_us``: Grasp's approach (lift, over, stand-off, pre-contact) in the hold run.
* ``tracking_rms_mm`` / ``tracking_max_mm``: three fingertips move 8 cm in free space along a
  Ruckig trajectory (0.5 m/s, 5 m/s^2, 50 m/s^3); error of the tips against the setpoint while
  moving (RMS) and over the move plus 0.1 s (max).
* ``hold_drift_mm``: ``bt_manip.testing.pinch_hold.pinch_lift_hold`` from the default pose
  (arena centre, yaw 0): the product's own tree, stock ``Grasp`` (planned at the *estimated*
  camera pose, three-fingertip pinch) then stock ``Reposition(hold: true)`` to a goal 5 cm
  above, run by the framework's ``Runner`` with the real collaborators; after the lift and
  0.5 s of settling it holds 10 s with Reposition's camera outer loop. The largest distance of
  the true object centre from where it was when the hold began. ``hold_lift_mm`` is the final
  true height above the initial one, ``hold_height_error_mm`` the final height minus the goal's,
  ``hold_dropped`` whether it fell (see the harness's drop rule). Without a grasp the hold keys
  are absent and ``missing`` says why.

Run: ``python bench/control_stack.py`` (about 30 s). ``--quick`` shortens the hold to 2 s;
``--ablation`` adds ``tracking_*_{plain,damping_only,inertia_only,with_bias}`` for the
controller with its feed-forward terms switched off or on one at a time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from bt_manip.control.impedance import ImpedanceController
from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.motion import FingertipTrajectory, MotionLimits
from bt_manip.control.robot import TIME_STEP_S
from bt_manip.sim.platform import CuboidPlatform, default_initial_object_pose
from bt_manip.testing.pinch_hold import pinch_lift_hold

DT = TIME_STEP_S
LIMITS = MotionLimits(max_velocity=0.5, max_acceleration=5.0, max_jerk=50.0)
APPROACH_LIMITS = MotionLimits(max_velocity=0.2, max_acceleration=2.0, max_jerk=20.0)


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


def measure_hold(hold_s: float) -> dict[str, object]:
    """Grasp, lift 5 cm, hold with the stock tree (``bt_manip.testing.pinch_hold``): drift, QP,
    timings."""
    report = pinch_lift_hold(default_initial_object_pose(), hold_s=hold_s)
    if not report.grasped:
        return {"missing": f"no grasp: {report.grasp_message}"}
    return {
        "hold_drift_mm": report.drift_mm,
        "hold_lift_mm": (report.final_height_m - report.initial_position[2]) * 1e3,
        "hold_height_error_mm": report.height_error_mm,
        "hold_dropped": report.dropped,
        "hold_s": hold_s,
        "qp_solve_us": report.qp_solve_us,
        "qp_allocate_us": report.qp_allocate_us,
        "qp_infeasible": int(sum(report.infeasible_allocations.values())),
        "qp_period_ms": report.qp_period_ms,
        "impedance_us": report.impedance_us,
        "qp_amortised_us": report.qp_amortised_us,
        "setpoint_us": report.setpoint_us,
        "approach_plan_us": report.approach_plan_us,
    }


def _json_number(value: object) -> object:
    """Floats rounded to 3 decimals; NaN (a part that did not run to its end) as null."""
    if isinstance(value, float):
        return round(value, 3) if np.isfinite(value) else None
    return value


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
    hold = measure_hold(2.0 if args.quick else 10.0)
    result.update(hold)
    tick = hold["impedance_us"] + hold["qp_amortised_us"] if "impedance_us" in hold else None
    result["controller_tick_us"] = tick
    if tick is not None:
        result["controller_ratio"] = tick / result["physics_step_us"]
        result["controller_target_met"] = tick <= 0.15 * result["physics_step_us"]
        result["command_tick_us"] = hold["impedance_us"] + hold["setpoint_us"]
    for key in ("hold_drift_mm", "qp_solve_us"):
        result.setdefault(key, None)
    print(json.dumps({key: _json_number(value) for key, value in result.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
