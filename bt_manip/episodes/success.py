"""The success criterion: is the cuboid at the goal after the last step?

"At the goal" (README, docs/results.md, ``summary.json``'s ``success_criterion``): with the true
object pose after the last step, horizontal distance to the goal < 1 cm and |height error|
< 1 cm; at level 4 also the long-axis angle (:func:`bt_manip.task.goals.long_axis_angle_error`,
rotation about the long axis free) < 15 deg.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

SUCCESS_POSITION_TOLERANCE_M = 0.01
"""Success: final xy distance and final |z| error each below this [m]."""
SUCCESS_AXIS_TOLERANCE_DEG = 15.0
"""Success at level 4: final long-axis angle error below this [deg]."""
SUCCESS_CRITERION = (
    f"final xy and |z| error < {SUCCESS_POSITION_TOLERANCE_M * 100:g} cm; "
    f"level 4 also long-axis error < {SUCCESS_AXIS_TOLERANCE_DEG:g} deg"
)
"""The criterion in words, as written into ``summary.json``."""


def final_errors(result: dict[str, Any]) -> dict[str, float] | None:
    """Final pose errors of a result.json mapping, or ``None`` without a final pose or goal.

    Returns:
        ``xy_error_m`` (horizontal distance), ``z_error_m`` (absolute height error) [m] and
        ``axis_error_deg`` (long-axis angle, :func:`bt_manip.task.goals.long_axis_angle_error`)
        [deg].
    """
    from bt_manip.task.goals import long_axis_angle_error

    final, goal = result.get("final_pose"), result.get("goal")
    if not final or not goal:
        return None
    delta = np.asarray(final["position"], dtype=float) - np.asarray(goal["position"], dtype=float)
    axis = long_axis_angle_error(goal["orientation"], final["orientation"])
    return {
        "xy_error_m": float(np.linalg.norm(delta[:2])),
        "z_error_m": float(abs(delta[2])),
        "axis_error_deg": math.degrees(axis),
    }


def is_success(level: int, errors: dict[str, float] | None) -> bool:
    """The success criterion (see the module docstring) for final ``errors`` at ``level``."""
    if errors is None:
        return False
    ok = (
        errors["xy_error_m"] < SUCCESS_POSITION_TOLERANCE_M
        and errors["z_error_m"] < SUCCESS_POSITION_TOLERANCE_M
    )
    if level == 4:
        ok = ok and errors["axis_error_deg"] < SUCCESS_AXIS_TOLERANCE_DEG
    return ok
