"""Episode telemetry: what a recording needs beyond ``trajectory.npz``, sampled at 100 Hz.

``trajectory.npz`` holds the 1 kHz true object pose, joint state and torques. A recording also
wants the fingertips, their targets, the commanded contact forces, the camera estimate and the
running score; :class:`Telemetry` collects them every ``every_steps`` physics steps (default 10,
i.e. 100 Hz of simulation time at 1 ms steps) and :meth:`Telemetry.write` stores them in
``telemetry.npz`` beside ``trajectory.npz``.

It only reads values the loop computes anyway, so an episode with telemetry is bit-identical to
one without (``tests/episodes/test_recording.py``):

* a step hook (``hook(step, t)``, run by the runner before each physics step) arms a sample
  every ``every_steps`` steps;
* :meth:`Telemetry.attach` wraps the controller's ``torques(q, dq, setpoint)`` on the instance:
  on an armed step it copies the setpoint the runner just sampled (targets, forces) and the tip
  positions the controller's own kinematics update computed for ``q`` (no extra kinematics
  call, no extra ``command.setpoint(t)`` call: a held-object command re-solves its QP on its own
  schedule and must be sampled exactly once per step), plus the estimator's current pose;
* :meth:`Telemetry.wrap_cost` wraps the per-step cost function and keeps the running sum.

``telemetry.npz`` keys (M samples; world frame, SI units, quaternions xyzw; rows of the (3, 3)
arrays are fingers 0, 120, 240):

=====================  ==========  ===========================================================
key                    shape       meaning
=====================  ==========  ===========================================================
``t``                  (M,)        simulation time of the sampled step [s] (``step * dt``)
``step``               (M,)        physics step index (int64)
``tip_position``       (M, 3, 3)   fingertip (tip-sphere centre) positions from the joint
                                   state the step's torques were computed from [m]
``tip_target``         (M, 3, 3)   commanded tip positions (the setpoint of that step) [m]
``tip_force``          (M, 3, 3)   commanded feed-forward contact forces, exerted by each tip
                                   on the object [N]
``estimate_position``  (M, 3)      the pose estimator's cuboid position [m] (NaN before the
                                   first camera frame is fused, or without an estimator)
``estimate_orientation`` (M, 4)    its orientation, xyzw (NaN likewise)
``score``              (M,)        minus the cost summed over the steps before ``t``
                                   (``result.json``'s score is the same sum over all steps)
``command_owner``      (M,)        node path of the command's owner (``""``: the runner's hold)
``sample_period_s``    ()          ``every_steps * dt`` [s]
=====================  ==========  ===========================================================

Cost: one Python call per step (the torque wrapper; an armed step copies 21 floats) and one per
step for the cost wrapper; measured with ``bench/episode.py --rerun`` (``docs/visualisation.md``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

DEFAULT_EVERY_STEPS = 10
"""Sample every 10 physics steps: 100 Hz at the task's 1 kHz."""

KEYS = (
    "t",
    "step",
    "tip_position",
    "tip_target",
    "tip_force",
    "estimate_position",
    "estimate_orientation",
    "score",
    "command_owner",
)


class Telemetry:
    """Collects tips, targets, forces, estimate and score every ``every_steps`` physics steps.

    Use it as a step hook after :meth:`attach` (``run_episode(telemetry=...)`` does both)::

        telemetry = Telemetry()
        telemetry.attach(context)                    # wraps context.controller.torques
        cost_fn = telemetry.wrap_cost(cost_fn)       # keeps the running score
        Runner(..., cost_fn=cost_fn, step_hooks=[telemetry])
        telemetry.write(out_dir / TELEMETRY_FILE)

    Args:
        every_steps: sample period in physics steps (>= 1; 10 at 1 kHz is 100 Hz).
    """

    def __init__(self, every_steps: int = DEFAULT_EVERY_STEPS) -> None:
        if isinstance(every_steps, bool) or not isinstance(every_steps, int) or every_steps < 1:
            raise ValueError(f"Telemetry every_steps must be an int >= 1, got {every_steps!r}")
        self.every_steps = every_steps
        self.time_step_s = 0.001
        self._context: Any = None
        self._armed: tuple[int, float] | None = None
        self._total_cost = 0.0
        self._t: list[float] = []
        self._step: list[int] = []
        self._tips: list[NDArray[np.float64]] = []
        self._targets: list[NDArray[np.float64]] = []
        self._forces: list[NDArray[np.float64]] = []
        self._estimate: list[NDArray[np.float64]] = []
        self._score: list[float] = []
        self._owner: list[str] = []
        self.__name__ = "telemetry"  # how the runner names a hook that raised

    # ------------------------------------------------------------------ wiring
    def attach(self, context: Any) -> None:
        """Wrap ``context.controller.torques`` (on the instance) to sample armed steps.

        Raises:
            ValueError: the context has no controller or kinematics, or telemetry is attached
                twice.
        """
        if self._context is not None:
            raise ValueError("Telemetry.attach: already attached to a context")
        controller = getattr(context, "controller", None)
        if controller is None or getattr(context, "kinematics", None) is None:
            raise ValueError("Telemetry.attach: the context needs a controller and kinematics")
        self._context = context
        self.time_step_s = float(getattr(context, "time_step_s", 0.001))
        inner: Callable[..., Any] = controller.torques
        telemetry = self

        def torques(q: Any, dq: Any, setpoint: Any) -> Any:
            tau = inner(q, dq, setpoint)
            if telemetry._armed is not None:
                telemetry._sample(setpoint)
            return tau

        controller.torques = torques

    def wrap_cost(self, cost_fn: Callable[[Any], float] | None) -> Callable[[Any], float] | None:
        """``cost_fn`` that also keeps the running sum (same value returned; ``None`` stays)."""
        if cost_fn is None:
            return None
        telemetry = self

        def cost(pose: Any) -> float:
            value = cost_fn(pose)
            telemetry._total_cost += float(value)
            return value

        return cost

    def __call__(self, step: int, t: float) -> None:
        """The step hook: arm a sample on every ``every_steps``-th step."""
        self._armed = (step, t) if step % self.every_steps == 0 else None

    # ------------------------------------------------------------------ sampling
    def _sample(self, setpoint: Any) -> None:
        step, t = self._armed  # type: ignore[misc]
        self._armed = None
        context = self._context
        state = getattr(context.kinematics, "state", None)
        tips = getattr(state, "tip_position", None)
        if tips is None:  # a kinematics without a cached state: ask it (no side effects then)
            tips = context.kinematics.tip_positions(context.robot_observation.position)
        estimate = np.full(7, np.nan)
        estimator = context.estimator
        if estimator is not None and getattr(estimator, "has_estimate", True):
            pose = estimator.pose
            estimate[:3] = pose.position
            estimate[3:] = pose.orientation
        owner = context.command_owner
        self._t.append(t)
        self._step.append(step)
        self._tips.append(np.array(tips, dtype=float).reshape(3, 3))
        self._targets.append(np.array(setpoint.position, dtype=float).reshape(3, 3))
        self._forces.append(np.array(setpoint.force, dtype=float).reshape(3, 3))
        self._estimate.append(estimate)
        self._score.append(-self._total_cost)
        self._owner.append("" if owner is None else str(getattr(owner, "node_path", owner)))

    # ------------------------------------------------------------------ output
    def __len__(self) -> int:
        return len(self._t)

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The recorded samples as the arrays of ``telemetry.npz`` (see the module docstring)."""
        n = len(self._t)
        estimate = np.array(self._estimate).reshape(n, 7)
        return {
            "t": np.array(self._t, dtype=float),
            "step": np.array(self._step, dtype=np.int64),
            "tip_position": np.array(self._tips).reshape(n, 3, 3),
            "tip_target": np.array(self._targets).reshape(n, 3, 3),
            "tip_force": np.array(self._forces).reshape(n, 3, 3),
            "estimate_position": estimate[:, :3],
            "estimate_orientation": estimate[:, 3:],
            "score": np.array(self._score, dtype=float),
            "command_owner": np.array(self._owner, dtype=str),
            "sample_period_s": np.array(self.every_steps * self.time_step_s),
        }

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write ``telemetry.npz`` (compressed) to ``path``; return it."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(target, **self.arrays())
        return target


def read_telemetry(path: str | os.PathLike[str]) -> dict[str, NDArray[Any]]:
    """The arrays of a ``telemetry.npz``, checked for the documented keys and shapes.

    Raises:
        ValueError: the file is unreadable or a key is missing or malformed (names the file).
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: np.asarray(data[name]) for name in data.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read telemetry ({exc})") from None
    shapes = {
        "t": (),
        "step": (),
        "tip_position": (3, 3),
        "tip_target": (3, 3),
        "tip_force": (3, 3),
        "estimate_position": (3,),
        "estimate_orientation": (4,),
        "score": (),
    }
    n = None
    for key, tail in shapes.items():
        array = arrays.get(key)
        if array is None or array.shape[1:] != tail or (n is not None and len(array) != n):
            raise ValueError(f"{path}: missing or malformed '{key}'")
        n = len(array)
    if "sample_period_s" in arrays and not math.isfinite(float(arrays["sample_period_s"])):
        raise ValueError(f"{path}: malformed 'sample_period_s'")
    return arrays
