"""Check a run against the robot's limits, from its ``trajectory.npz`` (``bt-manip check``).

:func:`check_run` reads the arrays ``bt-manip run`` writes (see
:func:`bt_manip.episodes.episode.write_outputs`) and compares them with the TriFingerPro limits:

* ``torque`` (N, 9) [N m]: every value finite and ``|tau| <= 0.397`` (the published limit,
  :data:`bt_manip.control.robot.TORQUE_LIMIT_NM`);
* ``joint_position`` (N, 9) [rad]: within the published joint limits, per finger
  low ``(-0.33, 0.0, -2.7)``, high ``(1.0, 1.57, 0.0)``;
* ``joint_velocity`` (N, 9) [rad/s]: ``|dq| <= 10`` (skipped with a note if the file has none).

No tolerance is added to any limit. A file written before ``joint_position`` was recorded fails
the joint check with a message saying so.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from bt_manip.control.robot import (
    JOINT_LOWER_LIMITS,
    JOINT_UPPER_LIMITS,
    MAX_JOINT_VELOCITY_RADPS,
    TORQUE_LIMIT_NM,
)
from bt_manip.episodes.run_dir import TRAJECTORY_FILE

"""TriFingerPro joint velocity limit [rad/s]."""


@dataclass(frozen=True)
class LimitCheck:
    """One limit compared with the trajectory.

    Attributes:
        name: ``torque``, ``joint_position`` or ``joint_velocity``.
        ok: whether the limit holds at every step (``None``: not checked).
        detail: one line with the numbers, e.g. ``max |tau| 0.3960 N m <= 0.397``.
    """

    name: str
    ok: bool | None
    detail: str


@dataclass(frozen=True)
class CheckReport:
    """All checks of one run.

    Attributes:
        path: the trajectory.npz checked.
        steps: number of rows (1 kHz steps).
        checks: the individual checks.
    """

    path: Path
    steps: int
    checks: tuple[LimitCheck, ...]

    @property
    def ok(self) -> bool:
        """True when no check failed (skipped ones do not count)."""
        return all(check.ok is not False for check in self.checks)

    def lines(self) -> list[str]:
        """Human-readable lines: a header, then ``name: OK|FAIL|SKIP  detail`` per check."""
        out = [f"{self.path}: {self.steps} steps ({self.steps / 1000:.3f} s at 1 kHz)"]
        for check in self.checks:
            verdict = {True: "OK", False: "FAIL", None: "SKIP"}[check.ok]
            out.append(f"  {check.name:<15} {verdict:<4}  {check.detail}")
        return out


def _worst(values: NDArray[np.float64], excess: NDArray[np.float64]) -> str:
    step, joint = np.unravel_index(int(np.argmax(excess)), excess.shape)
    return f"step {step} joint {joint}: {values[step, joint]:.4f}"


def check_torque(torque: NDArray[np.float64], limit_nm: float) -> LimitCheck:
    """``|tau| <= limit_nm`` and finite everywhere."""
    if torque.size == 0:
        return LimitCheck("torque", None, "no steps recorded")
    if not np.isfinite(torque).all():
        count = int((~np.isfinite(torque)).sum())
        return LimitCheck("torque", False, f"{count} non-finite values")
    magnitude = np.abs(torque)
    peak = float(magnitude.max())
    ok = peak <= limit_nm
    detail = f"max |tau| {peak:.4f} N m {'<=' if ok else '>'} limit {limit_nm} N m"
    if not ok:
        over = int((magnitude > limit_nm).sum())
        detail += f"; {over} values over, worst at {_worst(torque, magnitude)} N m"
    return LimitCheck("torque", ok, detail)


def check_joint_positions(
    q: NDArray[np.float64], low: NDArray[np.float64], high: NDArray[np.float64]
) -> LimitCheck:
    """``low <= q <= high`` per joint, everywhere."""
    if q.size == 0:
        return LimitCheck("joint_position", None, "no steps recorded")
    if not np.isfinite(q).all():
        return LimitCheck("joint_position", False, f"{int((~np.isfinite(q)).sum())} non-finite")
    excess = np.maximum(q - high, low - q)  # > 0 outside the limits
    worst = float(excess.max())
    ok = worst <= 0.0
    if ok:
        detail = f"within limits; smallest margin {-worst:.4f} rad"
    else:
        over = int((excess > 0).sum())
        detail = (
            f"outside the limits by up to {worst:.4f} rad ({over} values), worst at "
            f"{_worst(q, excess)} rad"
        )
    return LimitCheck("joint_position", ok, detail)


def check_joint_velocities(dq: NDArray[np.float64], limit_radps: float) -> LimitCheck:
    """``|dq| <= limit_radps`` everywhere."""
    if dq.size == 0:
        return LimitCheck("joint_velocity", None, "no steps recorded")
    if not np.isfinite(dq).all():
        return LimitCheck("joint_velocity", False, f"{int((~np.isfinite(dq)).sum())} non-finite")
    magnitude = np.abs(dq)
    peak = float(magnitude.max())
    ok = peak <= limit_radps
    detail = f"max |dq| {peak:.3f} rad/s {'<=' if ok else '>'} limit {limit_radps} rad/s"
    if not ok:
        detail += f", worst at {_worst(dq, magnitude)} rad/s"
    return LimitCheck("joint_velocity", ok, detail)


def _array(data: np.lib.npyio.NpzFile, key: str, path: Path) -> NDArray[np.float64] | None:
    if key not in data.files:
        return None
    array = np.asarray(data[key], dtype=float)
    if array.ndim != 2 or array.shape[1] != 9:
        raise ValueError(f"{path}: array {key!r} must have shape (N, 9), got {array.shape}")
    return array


def check_run(run_dir: str | os.PathLike[str]) -> CheckReport:
    """Check ``run_dir/trajectory.npz`` (or a trajectory.npz path) against the robot limits.

    Raises:
        ValueError: no such file, not an npz archive, no ``torque`` array, or wrong shapes.
    """
    path = Path(run_dir)
    if path.is_dir():
        path = path / TRAJECTORY_FILE
    if not path.is_file():
        raise ValueError(f"{path}: no such file (give a directory written by `bt-manip run`)")
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a readable .npz archive ({exc})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: not an .npz archive")
    with data:
        torque = _array(data, "torque", path)
        if torque is None:
            raise ValueError(f"{path}: no 'torque' array; is it a bt-manip trajectory.npz?")
        q = _array(data, "joint_position", path)
        dq = _array(data, "joint_velocity", path)
    checks = [check_torque(torque, TORQUE_LIMIT_NM)]
    if q is None:
        checks.append(
            LimitCheck(
                "joint_position",
                False,
                "no 'joint_position' array (written by an older bt-manip): rerun the episode",
            )
        )
    else:
        checks.append(check_joint_positions(q, JOINT_LOWER_LIMITS, JOINT_UPPER_LIMITS))
    if dq is None:
        checks.append(LimitCheck("joint_velocity", None, "no 'joint_velocity' array"))
    else:
        checks.append(check_joint_velocities(dq, MAX_JOINT_VELOCITY_RADPS))
    for array, name in ((q, "joint_position"), (dq, "joint_velocity")):
        if array is not None and array.shape[0] != torque.shape[0]:
            raise ValueError(
                f"{path}: {name} has {array.shape[0]} rows but torque has {torque.shape[0]}"
            )
    return CheckReport(path=path, steps=int(torque.shape[0]), checks=tuple(checks))
