"""Fault and noise injection for robustness runs: camera noise, a knock out of the grasp, and
physics randomisation, all drawn from the episode seed.

A :class:`FaultConfig` says *what* to inject (``bt-manip run`` / ``eval`` build one from
``--pose-noise``, ``--drop-at``, ``--friction-range``, ``--mass-range``, see
:mod:`bt_manip.cli.fault_options`);
:meth:`FaultConfig.realise` turns it into the concrete :class:`InjectedFaults` of one episode::

    faults = FaultConfig(pose_noise_m=0.002, pose_noise_rad=math.radians(2), drop_at_s=(5, 20))
    injected = faults.realise(seed=3)          # same seed -> same values, bit for bit
    config = injected.platform_config()        # PlatformConfig with noise, mass, friction
    hook = DropInjector(platform, injected)    # a runner step hook; knocks at drop_at_s

What each fault is:

* **Pose noise** (``pose_noise_m``, ``pose_noise_rad``): Gaussian noise on every camera frame,
  see :class:`bt_manip.sim.camera.CameraModel` (per-axis position sigma [m]; a rotation about a
  random
  axis whose angle has sigma ``pose_noise_rad``). The camera draws it from the platform's seed.
* **Drop** (``drop_at_s``): at that simulation time the grasp *lets go*: the contacts between
  the finger links and the cuboid are switched off (``pybullet.setCollisionFilterPair``) and the
  cuboid gets a knock, one linear impulse at its centre (``CuboidPlatform.apply_object_impulse``)
  that changes its velocity by ``knock_horizontal_mps`` in a horizontal direction drawn from the
  seed plus ``knock_downward_mps`` straight down (``J = m (v_h d + (0, 0, -v_down))``, ``m`` the
  episode's cuboid mass). It falls out of the fingertips onto the table. The contacts come back
  at the first step at which every fingertip sphere (radius
  :data:`bt_manip.control.robot.EFFECTIVE_TIP_RADIUS_M`) is at least :data:`RELEASE_CLEARANCE_M`
  from the cuboid (or after :data:`MAX_RELEASE_S`), so fingertips and cuboid do not
  interpenetrate when they return. Why not an impulse alone: with the stock pinch a knock was
  often absorbed by the fingers (the cuboid stayed held), and a downward knock of a cuboid on the
  table is absorbed by the table; releasing the contacts makes every drop a real drop. How far
  the cuboid lands and when the contacts return, measured: ``docs/reliability.md``.
  ``drop_at_s`` may be a ``(low, high)`` range: the time is then drawn
  uniformly from the seed.
* **Camera faults** (``camera_outlier_*``, ``camera_flip_rate``, ``camera_dropout_*``):
  outlier frames, 180-degree symmetry flips and gaps without frames, drawn per frame by
  :class:`bt_manip.sim.camera.CameraModel` from the platform seed (see :mod:`bt_manip.sim.camera`).
* **Friction** (``friction_range``): the fingertip-cuboid friction coefficient ``mu`` drawn
  uniformly in ``[low, high]``. It is applied as the finger links' lateral friction with the
  cuboid's own coefficient left at 1.0 (Bullet multiplies the two, so ``mu`` is exactly the
  fingertip-cuboid value and the table-cuboid friction stays 1.0). Nominal: 0.5.
* **Mass** (``mass_range_kg``): the cuboid mass [kg] drawn uniformly in ``[low, high]``.
  Nominal: 0.016.

Determinism: the values come from ``numpy.random.default_rng([seed, FAULT_STREAM])``, a stream of
its own (goal and initial pose use ``default_rng(seed)``, the context ``default_rng([seed, 1])``),
and all four draws are made in a fixed order whether or not their fault is enabled. So enabling
one fault never changes the goal, the initial pose, or the values of another fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

import bt_manip.task.cuboid as cuboid
from bt_manip.control.robot import EFFECTIVE_TIP_RADIUS_M, FINGER_LATERAL_FRICTION
from bt_manip.validators import finite_number, integer, non_negative_number, positive_number

FAULT_STREAM = 2
"""Second seed word of the fault generator ``default_rng([seed, FAULT_STREAM])``."""

NOMINAL_FINGERTIP_FRICTION = FINGER_LATERAL_FRICTION
"""Fingertip-cuboid friction coefficient without randomisation (pybullet's default)."""
NOMINAL_OBJECT_MASS_KG = cuboid.MASS_KG
"""Cuboid mass without randomisation [kg]."""
MAX_OBJECT_MASS_KG = 1.0
"""Largest mass accepted by ``mass_range_kg`` [kg] (catches grams given for kilograms)."""
DROP_REPORT_DELAY_S = 0.5
"""How long after the knock :class:`DropInjector` records the cuboid's true pose [s]."""
RELEASE_CLEARANCE_M = 0.002
"""Finger-cuboid contacts return once every fingertip is at least this far from the cuboid [m]."""
MAX_RELEASE_S = 1.0
"""Finger-cuboid contacts return at the latest this long after the knock [s]."""

DEFAULT_OUTLIER_RATE = 0.03
"""``--camera-faults``: fraction of camera frames that are outliers."""
DEFAULT_OUTLIER_MAX_M = 0.03
"""Largest position error of an outlier frame [m] (``--camera-outliers`` default)."""
DEFAULT_OUTLIER_MAX_RAD = math.radians(30.0)
"""Largest orientation error of an outlier frame [rad] (``--camera-outliers`` default)."""
DEFAULT_FLIP_RATE = 0.02
"""``--camera-faults``: fraction of frames turned 180 degrees about a short axis."""
DEFAULT_DROPOUT_MAX_GAP_S = 0.5
"""``--camera-faults``: longest gap without camera frames [s]."""
DEFAULT_DROPOUT_PERIOD_S = 10.0
"""Mean time between camera dropout gaps [s]."""


def _range(
    value: object, name: str, *, high_bound: float, zero_allowed: bool = False
) -> tuple[float, float]:
    """A ``(low, high)`` pair with ``0 < low <= high <= high_bound`` (``0 <=`` if allowed)."""
    if not isinstance(value, tuple | list) or len(value) != 2:
        raise TypeError(f"{name} must be a (low, high) pair, got {value!r}")
    low, high = (finite_number(v, name) for v in value)
    low_ok = low >= 0 if zero_allowed else low > 0
    if not (low_ok and low <= high <= high_bound):
        first = "0 <=" if zero_allowed else "0 <"
        raise ValueError(
            f"{name} must satisfy {first} low <= high <= {high_bound:g}, got ({low:g}, {high:g})"
        )
    return low, high


@dataclass(frozen=True)
class FaultConfig:
    """What to inject into an episode (all off by default).

    Attributes:
        pose_noise_m: camera position noise, standard deviation per world axis [m].
        pose_noise_rad: camera orientation noise, standard deviation of the angle [rad].
        drop_at_s: simulation time of the knock [s], a ``(low, high)`` range to draw it from,
            or ``None`` (no drop).
        friction_range: ``(low, high)`` of the fingertip-cuboid friction coefficient, or
            ``None`` (nominal 0.5).
        mass_range_kg: ``(low, high)`` of the cuboid mass [kg], or ``None`` (nominal 0.016).
        knock_horizontal_mps: horizontal velocity change of the knock [m/s].
        knock_downward_mps: downward velocity change of the knock [m/s].
        camera_outlier_rate: fraction of camera frames that are outliers, in [0, 1].
        camera_outlier_max_m: largest position error of an outlier frame [m].
        camera_outlier_max_rad: largest orientation error of an outlier frame [rad].
        camera_flip_rate: fraction of frames turned 180 degrees about a short axis, in [0, 1].
        camera_dropout_max_gap_s: longest gap without camera frames [s]; 0: no dropouts.
        camera_dropout_period_s: mean time between one gap's end and the next one's start [s].

    The camera faults are drawn per frame by the camera model
    (:class:`bt_manip.sim.camera.CameraModel`) from the platform seed.
    """

    pose_noise_m: float = 0.0
    pose_noise_rad: float = 0.0
    drop_at_s: float | tuple[float, float] | None = None
    friction_range: tuple[float, float] | None = None
    mass_range_kg: tuple[float, float] | None = None
    knock_horizontal_mps: float = 0.5
    knock_downward_mps: float = 0.2
    camera_outlier_rate: float = 0.0
    camera_outlier_max_m: float = DEFAULT_OUTLIER_MAX_M
    camera_outlier_max_rad: float = DEFAULT_OUTLIER_MAX_RAD
    camera_flip_rate: float = 0.0
    camera_dropout_max_gap_s: float = 0.0
    camera_dropout_period_s: float = DEFAULT_DROPOUT_PERIOD_S

    def __post_init__(self) -> None:
        for name in (
            "pose_noise_m",
            "pose_noise_rad",
            "knock_horizontal_mps",
            "knock_downward_mps",
            "camera_outlier_max_m",
            "camera_outlier_max_rad",
            "camera_dropout_max_gap_s",
        ):
            non_negative_number(getattr(self, name), f"FaultConfig.{name}")
        for name in ("camera_outlier_rate", "camera_flip_rate"):
            finite_number(getattr(self, name), f"FaultConfig.{name}", low=0.0, high=1.0)
        positive_number(self.camera_dropout_period_s, "FaultConfig.camera_dropout_period_s")
        if self.drop_at_s is not None:
            if isinstance(self.drop_at_s, tuple | list):
                value: Any = _range(
                    self.drop_at_s, "FaultConfig.drop_at_s", high_bound=math.inf, zero_allowed=True
                )
            else:
                value = non_negative_number(self.drop_at_s, "FaultConfig.drop_at_s")
            object.__setattr__(self, "drop_at_s", value)
        if self.friction_range is not None:
            value = _range(self.friction_range, "FaultConfig.friction_range", high_bound=10.0)
            object.__setattr__(self, "friction_range", value)
        if self.mass_range_kg is not None:
            value = _range(
                self.mass_range_kg,
                "FaultConfig.mass_range_kg",
                high_bound=MAX_OBJECT_MASS_KG,
            )
            object.__setattr__(self, "mass_range_kg", value)

    @property
    def latest_drop_s(self) -> float | None:
        """The latest time the knock can happen [s] (``None`` without a drop)."""
        if self.drop_at_s is None:
            return None
        return self.drop_at_s[1] if isinstance(self.drop_at_s, tuple) else self.drop_at_s

    def realise(self, seed: int) -> InjectedFaults:
        """The concrete values for the episode of ``seed`` (see the module docstring)."""
        rng = np.random.default_rng([integer(seed, "seed"), FAULT_STREAM])
        # Fixed draw order, every draw made: enabling one fault never shifts another's value.
        u_friction, u_mass, u_drop = rng.random(3)
        knock_angle = float(rng.uniform(0.0, 2.0 * math.pi))
        friction = NOMINAL_FINGERTIP_FRICTION
        if self.friction_range is not None:
            low, high = self.friction_range
            friction = low + (high - low) * float(u_friction)
        mass = NOMINAL_OBJECT_MASS_KG
        if self.mass_range_kg is not None:
            low, high = self.mass_range_kg
            mass = low + (high - low) * float(u_mass)
        drop_at: float | None = None
        if isinstance(self.drop_at_s, tuple):
            low, high = self.drop_at_s
            drop_at = low + (high - low) * float(u_drop)
        elif self.drop_at_s is not None:
            drop_at = float(self.drop_at_s)
        direction = (math.cos(knock_angle), math.sin(knock_angle))
        velocity = (
            self.knock_horizontal_mps * direction[0],
            self.knock_horizontal_mps * direction[1],
            -self.knock_downward_mps,
        )
        return InjectedFaults(
            config=self,
            pose_noise_m=self.pose_noise_m,
            pose_noise_rad=self.pose_noise_rad,
            fingertip_friction=friction,
            object_mass_kg=mass,
            drop_at_s=drop_at,
            knock_velocity_mps=velocity if drop_at is not None else None,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping of the requested faults (result.json ``faults.requested``)."""
        return {
            "pose_noise_m": self.pose_noise_m,
            "pose_noise_rad": self.pose_noise_rad,
            "drop_at_s": list(self.drop_at_s)
            if isinstance(self.drop_at_s, tuple)
            else self.drop_at_s,
            "friction_range": None if self.friction_range is None else list(self.friction_range),
            "mass_range_kg": None if self.mass_range_kg is None else list(self.mass_range_kg),
            "knock_horizontal_mps": self.knock_horizontal_mps,
            "knock_downward_mps": self.knock_downward_mps,
            "camera_outlier_rate": self.camera_outlier_rate,
            "camera_outlier_max_m": self.camera_outlier_max_m,
            "camera_outlier_max_rad": self.camera_outlier_max_rad,
            "camera_flip_rate": self.camera_flip_rate,
            "camera_dropout_max_gap_s": self.camera_dropout_max_gap_s,
            "camera_dropout_period_s": self.camera_dropout_period_s,
        }


@dataclass(frozen=True)
class InjectedFaults:
    """The faults of one episode, as drawn by :meth:`FaultConfig.realise`.

    Attributes:
        config: what was requested.
        pose_noise_m / pose_noise_rad: camera noise standard deviations [m] / [rad].
        fingertip_friction: fingertip-cuboid friction coefficient used.
        object_mass_kg: cuboid mass used [kg].
        drop_at_s: simulation time of the knock [s], or ``None``.
        knock_velocity_mps: (3,) velocity change of the knock, world frame [m/s], or ``None``.
    """

    config: FaultConfig
    pose_noise_m: float
    pose_noise_rad: float
    fingertip_friction: float
    object_mass_kg: float
    drop_at_s: float | None
    knock_velocity_mps: tuple[float, float, float] | None

    def platform_config(self, base: Any = None) -> Any:
        """``base`` (default ``PlatformConfig()``) with this episode's noise, mass and friction.

        The cuboid's own friction is set to 1.0, so ``fingertip_friction`` is the
        fingertip-cuboid coefficient and the table-cuboid one is 1.0.
        """
        from bt_manip.sim.platform import PlatformConfig

        base = PlatformConfig() if base is None else base
        config = self.config
        camera = replace(
            base.camera,
            position_noise_m=self.pose_noise_m,
            orientation_noise_rad=self.pose_noise_rad,
            outlier_rate=config.camera_outlier_rate,
            outlier_max_position_m=config.camera_outlier_max_m,
            outlier_max_orientation_rad=config.camera_outlier_max_rad,
            flip_rate=config.camera_flip_rate,
            dropout_max_gap_s=config.camera_dropout_max_gap_s,
            dropout_period_s=config.camera_dropout_period_s,
        )
        return replace(
            base,
            camera=camera,
            object_mass_kg=self.object_mass_kg,
            object_friction=1.0,
            fingertip_friction=self.fingertip_friction,
        )

    def knock_impulse(self) -> np.ndarray | None:
        """(3,) impulse of the knock, world frame [N·s] (mass times velocity change), or None."""
        if self.knock_velocity_mps is None:
            return None
        return self.object_mass_kg * np.asarray(self.knock_velocity_mps, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (result.json ``faults``): requested and drawn values."""
        impulse = self.knock_impulse()
        return {
            "requested": self.config.to_dict(),
            "pose_noise_mm": self.pose_noise_m * 1000.0,
            "pose_noise_deg": math.degrees(self.pose_noise_rad),
            "fingertip_friction": self.fingertip_friction,
            "object_mass_kg": self.object_mass_kg,
            "drop_at_s": self.drop_at_s,
            "knock_velocity_mps": None
            if self.knock_velocity_mps is None
            else list(self.knock_velocity_mps),
            "knock_impulse_ns": None if impulse is None else impulse.tolist(),
        }


class DropInjector:
    """Runner step hook that knocks the cuboid out of the grasp once, at ``faults.drop_at_s``.

    Call it as ``hook(step, t)`` at the start of every physics step (``t`` = simulation time [s]
    of the step about to run). At the first step with ``t >= drop_at_s`` it switches the
    finger-cuboid contacts off and applies the knock impulse (it acts during that step); at each
    later step it switches the contacts back on as soon as the fingers are clear (see the module
    docstring). It records the true cuboid pose just before the knock and
    :data:`DROP_REPORT_DELAY_S` later, for :meth:`report` (true poses are for the record only,
    never for control).

    Args:
        platform: a ``CuboidPlatform`` (``apply_object_impulse``, ``get_true_object_pose``,
            ``pybullet_client_id``, ``finger_id``, ``object_id``).
        faults: the episode's faults; a no-op when ``faults.drop_at_s`` is None.
    """

    def __init__(self, platform: Any, faults: InjectedFaults) -> None:
        self.platform = platform
        self.faults = faults
        self.fired_at_s: float | None = None
        self.contacts_back_at_s: float | None = None
        self.pose_before: dict[str, list[float]] | None = None
        self.pose_after: dict[str, list[float]] | None = None

    def __call__(self, step: int, t: float) -> None:
        drop_at = self.faults.drop_at_s
        if drop_at is None:
            return
        if self.fired_at_s is None:
            if t + 1e-12 >= drop_at:
                self.pose_before = _pose(self.platform.get_true_object_pose())
                self._set_finger_contacts(enabled=False)
                self.platform.apply_object_impulse(self.faults.knock_impulse())
                self.fired_at_s = t
            return
        if self.contacts_back_at_s is None and (
            self._fingers_clear() or t + 1e-12 >= self.fired_at_s + MAX_RELEASE_S
        ):
            self._set_finger_contacts(enabled=True)
            self.contacts_back_at_s = t
        if self.pose_after is None and t + 1e-12 >= self.fired_at_s + DROP_REPORT_DELAY_S:
            self.pose_after = _pose(self.platform.get_true_object_pose())

    def _finger_links(self) -> range:
        import pybullet

        count = pybullet.getNumJoints(
            self.platform.finger_id, physicsClientId=self.platform.pybullet_client_id
        )
        return range(-1, count)

    def _set_finger_contacts(self, enabled: bool) -> None:
        import pybullet

        client = self.platform.pybullet_client_id
        for link in self._finger_links():
            pybullet.setCollisionFilterPair(
                self.platform.finger_id,
                self.platform.object_id,
                link,
                -1,
                int(enabled),
                physicsClientId=client,
            )

    def _fingers_clear(self) -> bool:
        """Whether every fingertip sphere is at least RELEASE_CLEARANCE_M from the cuboid.

        Geometric (pybullet's closest-point queries honour the disabled collision pair)."""
        pose = self.platform.get_true_object_pose()
        tips = np.asarray(self.platform.get_tip_positions(), dtype=float)
        distance = cuboid.surface_distance(tips, pose.position, pose.orientation)  # < 0 inside
        return bool((distance - EFFECTIVE_TIP_RADIUS_M >= RELEASE_CLEARANCE_M).all())

    def report(self) -> dict[str, Any] | None:
        """What happened: ``fired_at_s``, ``contacts_back_at_s``, ``pose_before``,
        ``pose_after_0.5s`` (true poses), ``displacement_m`` (centre, between the two) and
        ``height_drop_m`` (centre height lost); ``None`` without a drop. Entries the episode did
        not last long enough for are ``None``."""
        if self.faults.drop_at_s is None:
            return None
        displacement = height_drop = None
        if self.pose_before is not None and self.pose_after is not None:
            before = np.asarray(self.pose_before["position"])
            after = np.asarray(self.pose_after["position"])
            displacement = float(np.linalg.norm(after - before))
            height_drop = float(before[2] - after[2])
        return {
            "fired_at_s": self.fired_at_s,
            "contacts_back_at_s": self.contacts_back_at_s,
            "pose_before": self.pose_before,
            f"pose_after_{DROP_REPORT_DELAY_S:g}s": self.pose_after,
            "displacement_m": displacement,
            "height_drop_m": height_drop,
        }


def _pose(pose: Any) -> dict[str, list[float]]:
    return {
        "position": [float(v) for v in np.asarray(pose.position, dtype=float).reshape(-1)],
        "orientation": [float(v) for v in np.asarray(pose.orientation, dtype=float).reshape(-1)],
    }
