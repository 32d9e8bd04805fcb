"""The fault-injection options of ``bt-manip run`` and ``eval``: parsing only.

:func:`add_arguments` adds ``--pose-noise MM,DEG``, ``--drop-at SECONDS|LOW,HIGH``,
``--friction-range LO,HI``, ``--mass-range LO,HI`` and the camera faults ``--camera-outliers
RATE[,MAX_MM,MAX_DEG]``, ``--camera-dropouts MAX_GAP_S[,PERIOD_S]``, ``--camera-flips RATE`` and
``--camera-faults`` (all three at their defaults: 3 % outliers up to 30 mm / 30 deg, gaps of up
to 0.5 s about every 10 s, 2 % flips; an explicit option overrides its part);
:func:`from_args` turns them into the
:class:`~bt_manip.sim.faults.FaultConfig` that :mod:`bt_manip.sim.faults` injects. Every bad value
raises ``ValueError`` naming the option.
"""

from __future__ import annotations

import argparse
import math

import bt_manip.sim.faults as fault_defaults
from bt_manip.sim.faults import FaultConfig

_OPTIONS = (
    "pose_noise",
    "drop_at",
    "friction_range",
    "mass_range",
    "camera_outliers",
    "camera_dropouts",
    "camera_flips",
)
"""Namespace attributes of the options :func:`add_arguments` adds."""


def _numbers(text: str, option: str, count: int, meaning: str) -> list[float]:
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{option} must be {meaning}, got {text!r}")
    return values


def parse_pose_noise(text: str) -> tuple[float, float]:
    """``"2,2"`` (millimetres, degrees) -> ``(0.002, 0.0349...)`` (metres, radians)."""
    mm, deg = _numbers(text, "--pose-noise", 2, "MM,DEG with two finite numbers >= 0, e.g. 2,2")
    if mm < 0 or deg < 0:
        raise ValueError(f"--pose-noise must be >= 0 (MM,DEG), got {text!r}")
    return mm / 1000.0, math.radians(deg)


def parse_drop_at(text: str) -> float | tuple[float, float]:
    """``"3.5"`` -> 3.5 s; ``"2,10"`` -> a uniform draw in [2, 10] s per episode seed."""
    parts = str(text).split(",")
    meaning = "SECONDS or LOW,HIGH (simulation time >= 0), e.g. 3.5 or 2,10"
    values = _numbers(text, "--drop-at", len(parts) if len(parts) in (1, 2) else 0, meaning)
    if any(v < 0 for v in values) or (len(values) == 2 and values[0] > values[1]):
        raise ValueError(f"--drop-at must be {meaning}, got {text!r}")
    return values[0] if len(values) == 1 else (values[0], values[1])


def parse_range(text: str, option: str) -> tuple[float, float]:
    """``"0.3,0.7"`` -> ``(0.3, 0.7)``; ``option`` names the flag in the error."""
    low, high = _numbers(text, option, 2, "LO,HI with two finite numbers, e.g. 0.3,0.7")
    if not 0 < low <= high:
        raise ValueError(f"{option} must satisfy 0 < LO <= HI, got {text!r}")
    return low, high


def _rate(value: float, text: str, option: str, meaning: str) -> float:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{option} must be {meaning}, got {text!r}")
    return value


def parse_camera_outliers(text: str) -> tuple[float, float, float]:
    """``"3"`` or ``"3,30,30"`` (percent of frames, largest error [mm], [deg]) ->
    ``(0.03, 0.03, 0.5236)`` (fraction, metres, radians); sizes default to 30 mm / 30 deg."""
    parts = str(text).split(",")
    meaning = "RATE_PCT[,MAX_MM,MAX_DEG] with RATE_PCT in [0, 100] and sizes >= 0, e.g. 3,30,30"
    count = len(parts) if len(parts) in (1, 3) else 0
    values = _numbers(text, "--camera-outliers", count, meaning)
    rate = _rate(values[0] / 100.0, text, "--camera-outliers", meaning)
    if len(values) == 1:
        return rate, fault_defaults.DEFAULT_OUTLIER_MAX_M, fault_defaults.DEFAULT_OUTLIER_MAX_RAD
    if values[1] < 0 or values[2] < 0:
        raise ValueError(f"--camera-outliers must be {meaning}, got {text!r}")
    return rate, values[1] / 1000.0, math.radians(values[2])


def parse_camera_dropouts(text: str) -> tuple[float, float]:
    """``"0.5"`` or ``"0.5,10"`` (longest gap [s], mean period [s]) -> ``(0.5, 10.0)``."""
    parts = str(text).split(",")
    meaning = "MAX_GAP_S[,PERIOD_S] with MAX_GAP_S >= 0 and PERIOD_S > 0, e.g. 0.5,10"
    count = len(parts) if len(parts) in (1, 2) else 0
    values = _numbers(text, "--camera-dropouts", count, meaning)
    period = values[1] if len(values) == 2 else fault_defaults.DEFAULT_DROPOUT_PERIOD_S
    if values[0] < 0 or period <= 0:
        raise ValueError(f"--camera-dropouts must be {meaning}, got {text!r}")
    return values[0], period


def parse_camera_flips(text: str) -> float:
    """``"2"`` (percent of frames) -> 0.02."""
    meaning = "RATE_PCT in [0, 100], e.g. 2"
    (value,) = _numbers(text, "--camera-flips", 1, meaning)
    return _rate(value / 100.0, text, "--camera-flips", meaning)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--pose-noise``, ``--drop-at``, ``--friction-range``, ``--mass-range`` and the camera
    fault options to an argparse parser (``bt-manip run`` and ``eval``); read them back with
    :func:`from_args`."""
    group = parser.add_argument_group("fault injection (docs/reliability.md)")
    group.add_argument(
        "--pose-noise",
        metavar="MM,DEG",
        help="Gaussian camera pose noise: position sigma [mm] per axis, orientation sigma [deg]",
    )
    group.add_argument(
        "--drop-at",
        metavar="SECONDS",
        help="knock the cuboid out of the grasp at this simulation time [s] (or LOW,HIGH: "
        "drawn from the seed)",
    )
    group.add_argument(
        "--friction-range",
        metavar="LO,HI",
        help="fingertip-cuboid friction coefficient drawn uniformly from the seed (nominal 0.5)",
    )
    group.add_argument(
        "--mass-range",
        metavar="LO,HI",
        help="cuboid mass [kg] drawn uniformly from the seed (nominal 0.016)",
    )
    group.add_argument(
        "--camera-outliers",
        metavar="PCT[,MM,DEG]",
        help="outlier camera frames: PCT %% of frames off by up to MM mm and DEG deg "
        "(default sizes 30,30)",
    )
    group.add_argument(
        "--camera-dropouts",
        metavar="GAP_S[,PERIOD_S]",
        help="camera gaps of up to GAP_S s without frames, about every PERIOD_S s (default 10)",
    )
    group.add_argument(
        "--camera-flips",
        metavar="PCT",
        help="PCT %% of camera frames turned 180 deg about a short axis (the cuboid's ends "
        "confused)",
    )
    group.add_argument(
        "--camera-faults",
        action="store_true",
        help="all three camera faults at their defaults (3 %% outliers up to 30 mm / 30 deg, "
        "gaps up to 0.5 s about every 10 s, 2 %% flips); the options above override parts",
    )


def from_args(args: argparse.Namespace) -> FaultConfig | None:
    """The :class:`FaultConfig` of parsed :func:`add_arguments` options (``None``: none given)."""
    texts = [getattr(args, name, None) for name in _OPTIONS]
    camera_faults = bool(getattr(args, "camera_faults", False))
    if all(text is None for text in texts) and not camera_faults:
        return None
    noise_m, noise_rad = (0.0, 0.0)
    if args.pose_noise is not None:
        noise_m, noise_rad = parse_pose_noise(args.pose_noise)
    outliers = (0.0, fault_defaults.DEFAULT_OUTLIER_MAX_M, fault_defaults.DEFAULT_OUTLIER_MAX_RAD)
    dropouts = (0.0, fault_defaults.DEFAULT_DROPOUT_PERIOD_S)
    flips = 0.0
    if camera_faults:
        outliers = (fault_defaults.DEFAULT_OUTLIER_RATE, *outliers[1:])
        dropouts = (fault_defaults.DEFAULT_DROPOUT_MAX_GAP_S, dropouts[1])
        flips = fault_defaults.DEFAULT_FLIP_RATE
    if getattr(args, "camera_outliers", None) is not None:
        outliers = parse_camera_outliers(args.camera_outliers)
    if getattr(args, "camera_dropouts", None) is not None:
        dropouts = parse_camera_dropouts(args.camera_dropouts)
    if getattr(args, "camera_flips", None) is not None:
        flips = parse_camera_flips(args.camera_flips)
    try:
        return FaultConfig(
            camera_outlier_rate=outliers[0],
            camera_outlier_max_m=outliers[1],
            camera_outlier_max_rad=outliers[2],
            camera_flip_rate=flips,
            camera_dropout_max_gap_s=dropouts[0],
            camera_dropout_period_s=dropouts[1],
            pose_noise_m=noise_m,
            pose_noise_rad=noise_rad,
            drop_at_s=None if args.drop_at is None else parse_drop_at(args.drop_at),
            friction_range=None
            if args.friction_range is None
            else parse_range(args.friction_range, "--friction-range"),
            mass_range_kg=None
            if args.mass_range is None
            else parse_range(args.mass_range, "--mass-range"),
        )
    except ValueError as exc:
        message = str(exc).replace("FaultConfig.friction_range", "--friction-range")
        message = message.replace("FaultConfig.mass_range_kg", "--mass-range (kg)")
        raise ValueError(message) from None
