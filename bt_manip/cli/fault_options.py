"""The fault-injection options of ``bt-manip run`` and ``eval``: parsing only.

:func:`add_arguments` adds ``--pose-noise MM,DEG``, ``--drop-at SECONDS|LOW,HIGH``,
``--friction-range LO,HI`` and ``--mass-range LO,HI``; :func:`from_args` turns them into the
:class:`~bt_manip.sim.faults.FaultConfig` that :mod:`bt_manip.sim.faults` injects. Every bad value
raises ``ValueError`` naming the option.
"""

from __future__ import annotations

import argparse
import math

from bt_manip.sim.faults import FaultConfig

_OPTIONS = ("pose_noise", "drop_at", "friction_range", "mass_range")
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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--pose-noise``, ``--drop-at``, ``--friction-range``, ``--mass-range`` to an argparse
    parser (``bt-manip run`` and ``eval``); read them back with :func:`from_args`."""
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


def from_args(args: argparse.Namespace) -> FaultConfig | None:
    """The :class:`FaultConfig` of parsed :func:`add_arguments` options (``None``: none given)."""
    texts = [getattr(args, name, None) for name in _OPTIONS]
    if all(text is None for text in texts):
        return None
    noise_m, noise_rad = (0.0, 0.0)
    if args.pose_noise is not None:
        noise_m, noise_rad = parse_pose_noise(args.pose_noise)
    try:
        return FaultConfig(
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
