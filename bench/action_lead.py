"""What one more step of action lead costs the impedance law: a tip step response (not a test).

``ControlLoop.action_lead_steps = L`` applies the torque computed from observation t at step
t + L (``docs/realtime.md``, "Actions queued ahead"). This benchmark reproduces that data
dependency on the stepped simulator, deterministically and without a wall clock: the torques
go through a queue L deep (the first L are zero), each computed with
``ControlLoop.compute(t + L, (t + L) dt, observation t, horizon)``, the real controller and
gains, with the loop's position prediction (``horizon = L dt``, as ``ControlLoop.run`` does) and
without it (``horizon = 0``: ``predict_positions = False``). The
fingers hold their start tips, and at ``--step-at`` every tip's setpoint jumps by ``--step``
(world frame). Per lead and prediction, one JSON line:

* ``overshoot_mm``: the largest excursion of a tip past its new setpoint, along the step;
* ``settle_ms``: when every tip stays within ``--band`` of its new setpoint (from the step;
  ``null``: not within it at the end);
* ``residual_mm``: the largest tip error over the last 100 ms of the run;
* ``torque_chatter_nm``: RMS of the step-to-step torque change over the run after the step
  (how much the law oscillates; 0 for a smooth torque).

Run: ``python bench/action_lead.py`` (leads 1-4, a 2 cm step up; about 15 s).
"""

from __future__ import annotations

import argparse
import json
from collections import deque

import numpy as np

from bt_manip.control.command import FingertipSetpoint, HoldPosition
from bt_manip.control.impedance import ImpedanceController
from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.loop import MAX_ACTION_LEAD_STEPS, ControlLoop, checked_action_lead
from bt_manip.control.mailbox import CommandMailbox
from bt_manip.sim.platform import CuboidPlatform


class _TipStep:
    """Hold ``start`` (3, 3) [m, world] until ``at_s``, then ``start + step``."""

    def __init__(self, start: np.ndarray, step: np.ndarray, at_s: float) -> None:
        self.before, self.after, self.at_s = HoldPosition(start), HoldPosition(start + step), at_s

    def setpoint(self, t: float) -> FingertipSetpoint:
        return (self.before if t < self.at_s - 1e-9 else self.after).setpoint(t)


def step_response(
    lead: int,
    predict: bool,
    step_m: np.ndarray,
    step_at_s: float,
    duration_s: float,
    band_m: float,
) -> dict[str, object]:
    """One lead's step response (see the module docstring)."""
    platform = CuboidPlatform()
    kinematics = TriFingerKinematics()
    try:
        start = np.asarray(platform.get_tip_positions(), dtype=float).reshape(3, 3)
        mailbox = CommandMailbox()
        loop = ControlLoop(platform, ImpedanceController(TriFingerKinematics()), mailbox)
        mailbox.post(_TipStep(start, np.broadcast_to(step_m, (3, 3)), step_at_s), None)
        dt = platform.time_step_s
        horizon = lead * dt if predict else 0.0
        n = round(duration_s / dt)
        queue = deque(np.zeros(9) for _ in range(lead))
        tips = np.empty((n, 3, 3))
        torques = np.empty((n, 9))
        for t in range(n):
            torques[t] = queue.popleft()
            index = platform.append_desired_action(platform.Action(torque=torques[t]))
            observation = platform.get_robot_observation(index)
            tips[t] = np.asarray(kinematics.tip_positions(observation.position)).reshape(3, 3)
            tau, fault = loop.compute(t + lead, (t + lead) * dt, observation, horizon)
            if fault is not None:
                raise RuntimeError(f"lead {lead}: {fault.stage} fault at step {t}: {fault.error}")
            queue.append(tau)
    finally:
        platform.close()
    first = round(step_at_s / dt)
    target = start + step_m
    error = tips[first:] - target  # (k, 3, 3) [m]
    direction = step_m / np.linalg.norm(step_m)
    past = np.einsum("kfi,i->kf", error, direction)  # > 0: beyond the new setpoint
    distance = np.linalg.norm(error, axis=2).max(axis=1)  # worst tip per step [m]
    outside = np.flatnonzero(distance > band_m)
    settled = distance[-1] <= band_m
    settle = (outside[-1] + 1) * dt if outside.size else 0.0
    tail = round(0.1 / dt)
    return {
        "action_lead_steps": lead,
        "predict_positions": predict,
        "overshoot_mm": float(max(past.max(), 0.0) * 1e3),
        "settle_ms": float(settle * 1e3) if settled else None,  # None: not within the band
        "residual_mm": float(distance[-tail:].max() * 1e3),
        "torque_chatter_nm": float(np.sqrt(np.mean(np.diff(torques[first:], axis=0) ** 2))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--leads", default="1,2,3,4", help="comma-separated action leads")
    parser.add_argument("--step", default="0,0,0.02", help="tip step x,y,z [m, world]")
    parser.add_argument("--step-at", type=float, default=0.5, help="when the step comes [s]")
    parser.add_argument("--duration", type=float, default=1.5, help="run length [s]")
    parser.add_argument("--band", type=float, default=0.001, help="settling band [m]")
    args = parser.parse_args()
    step = np.array([float(v) for v in args.step.split(",")])
    if step.shape != (3,) or not np.linalg.norm(step) > 0:
        parser.error(f"--step: expected three numbers, not all zero, got {args.step!r}")
    try:
        leads = [checked_action_lead(int(v)) for v in args.leads.split(",")]
    except ValueError:
        parser.error(
            f"--leads: expected integers from 1 to {MAX_ACTION_LEAD_STEPS}, got {args.leads!r}"
        )
    for lead in leads:
        for predict in (True, False):
            line = step_response(lead, predict, step, args.step_at, args.duration, args.band)
            print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
