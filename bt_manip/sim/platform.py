"""Simulated TriFingerPro with the RRC 2020 Phase 3 cuboid, behind the real robot's interface.

:class:`CuboidPlatform` wraps trifinger_simulation's ``SimFinger`` (finger type
``"trifingerpro"``, 1 kHz) and a ``collision_objects.Cuboid`` (0.02 x 0.08 x 0.02 m, 16 g).
Its methods follow ``robot_fingers.TriFingerPlatformFrontend`` /
``trifinger_simulation.TriFingerPlatform`` (``Action``, ``append_desired_action``,
``get_robot_observation``, ``get_camera_observation``, ``get_applied_action``,
``get_timestamp_ms``, ``get_current_timeindex``), so a controller written against it can drive the
real robot. The simulation-only extras (true pose, pose reset, impulses) are marked as such;
see ``docs/platform.md`` for the mapping.

What differs from the stock ``TriFingerPlatform``:

* no per-step deep-copy log (that log grows without bound and slows every step);
* the object pose a controller sees comes from :mod:`bt_manip.sim.camera` (rate, delay and noise
  configurable, seeded), and the true pose is available separately for scoring;
* finger friction is applied for real (``SimFinger``'s own ``changeDynamics`` is silently
  ignored by pybullet 3.2.7 because it passes ``maxJointVelocity``), defaulting to pybullet's
  0.5 so results match the stock simulator;
* several platforms can live in one process, one after another or at the same time
  (see :meth:`CuboidPlatform.close`).

Units: SI (m, rad, N, N·m, s); positions world frame; quaternions xyzw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet
import trifinger_simulation
from numpy.typing import ArrayLike, NDArray
from trifinger_simulation import collision_objects
from trifinger_simulation.observation import Observation
from trifinger_simulation.sim_finger import SimFinger
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.robot import (
    DEFAULT_JOINT_POSITION,
    FINGER_LATERAL_FRICTION,
    MAX_MOTOR_TORQUE_NM,
    N_JOINTS,
    SAFETY_KD,
    TIME_STEP_S,
    TIP_LINK_NAMES,
)
from bt_manip.sim.camera import CameraModel, CameraObservation, DelayedPoseCamera
from bt_manip.task import cuboid
from bt_manip.validators import (
    finite_vector,
    integer,
    non_negative_number,
    positive_number,
    unit_quaternion,
)

Action = trifinger_simulation.Action
"""The robot action type (``torque``, ``position``, ``position_kp``, ``position_kd``; (9,) each)."""


@dataclass(frozen=True)
class PlatformConfig:
    """Physical and sensing parameters of the simulated platform.

    Attributes:
        time_step_s: Simulation and control period [s] (1 kHz like the real robot).
        camera: Object-pose camera model (rate, delay, noise), see :mod:`bt_manip.sim.camera`.
        object_mass_kg: Cuboid mass [kg].
        object_friction: Cuboid lateral friction coefficient (Bullet multiplies the two bodies'
            coefficients, so fingertip-cuboid friction is ``fingertip_friction * object_friction``
            and table-cuboid friction is ``1.0 * object_friction``).
        object_spinning_friction: Cuboid spinning friction (torsional, Bullet units).
        object_restitution: Cuboid restitution.
        fingertip_friction: Lateral friction of all finger links. 0.5 is pybullet's default, i.e.
            exactly what the stock trifinger_simulation gives (effective mu = 0.5 against the
            cuboid); see ``docs/platform.md``.
        settle_time_s: Physics time the cuboid is left to settle under gravity before the first
            step (the fingers are held at their initial joint position meanwhile) [s].
    """

    time_step_s: float = TIME_STEP_S
    camera: CameraModel = field(default_factory=CameraModel)
    object_mass_kg: float = cuboid.MASS_KG
    object_friction: float = cuboid.LATERAL_FRICTION
    object_spinning_friction: float = cuboid.SPINNING_FRICTION
    object_restitution: float = cuboid.RESTITUTION
    fingertip_friction: float = FINGER_LATERAL_FRICTION
    settle_time_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ("time_step_s", "object_mass_kg"):
            positive_number(getattr(self, name), f"PlatformConfig.{name}")
        for name in (
            "object_friction",
            "object_spinning_friction",
            "object_restitution",
            "fingertip_friction",
            "settle_time_s",
        ):
            non_negative_number(getattr(self, name), f"PlatformConfig.{name}")
        if not isinstance(self.camera, CameraModel):
            raise TypeError(
                f"PlatformConfig.camera must be a CameraModel, got {type(self.camera).__name__}"
            )


def _make_action(
    torque: ArrayLike | None = None, position: ArrayLike | None = None
) -> trifinger_simulation.Action:
    """Build a TriFingerPro action like ``SimFinger.Action``.

    Args:
        torque: (9,) joint torques [N·m]; zeros by default.
        position: (9,) joint position targets [rad] for SimFinger's PD controller; NaN (the
            default) disables it per joint.
    """
    torque_array = (
        np.zeros(N_JOINTS) if torque is None else finite_vector(torque, N_JOINTS, "torque")
    )
    if position is None:
        position_array = np.full(N_JOINTS, np.nan)
    else:
        position_array = np.asarray(position, dtype=float).reshape(-1)
        if position_array.shape != (N_JOINTS,):
            raise ValueError(f"position must have {N_JOINTS} elements, got {position_array.shape}")
    return trifinger_simulation.Action(torque_array, position_array)


def default_initial_object_pose() -> move_cuboid.Pose:
    """The cuboid lying flat at the arena centre, long axis along world y."""
    return move_cuboid.Pose(
        position=np.array([0.0, 0.0, cuboid.RESTING_HEIGHT_M]),
        orientation=np.array([0.0, 0.0, 0.0, 1.0]),
    )


class CuboidPlatform:
    """TriFingerPro + cuboid simulation with the ``TriFingerPlatformFrontend`` interface.

    Time index semantics are those of the real frontend: ``t = append_desired_action(action)``
    returns the index at which ``action`` is applied; ``get_robot_observation(t)`` is the robot
    state *before* that action acted (``t + 1`` gives the state after it);
    ``get_camera_observation(t)`` is the newest camera frame visible at ``t``. Each call of
    ``append_desired_action`` advances the physics by one ``time_step_s``.

    Example::

        with CuboidPlatform(seed=3) as platform:
            action = platform.Action(torque=np.zeros(9))
            for _ in range(1000):
                t = platform.append_desired_action(action)
                q = platform.get_robot_observation(t).position
                pose = platform.get_camera_observation(t).object_pose
    """

    Action = staticmethod(_make_action)
    """``CuboidPlatform.Action(torque=None, position=None)``, like ``SimFinger.Action``."""

    def __init__(
        self,
        initial_object_pose: move_cuboid.Pose | None = None,
        config: PlatformConfig | None = None,
        seed: int = 0,
        visualization: bool = False,
        initial_robot_position: ArrayLike | None = None,
    ) -> None:
        """Create the simulation, place robot and cuboid, and let the cuboid settle.

        Args:
            initial_object_pose: Anything with ``position`` (3,) [m] and ``orientation`` (4,) xyzw;
                defaults to lying flat at the centre (z = 0.01 m).
            config: Physical and camera parameters; defaults to :class:`PlatformConfig`.
            seed: Seed of the camera noise generator.
            visualization: Open the pybullet GUI instead of a headless DIRECT client.
            initial_robot_position: (9,) joint angles [rad]; defaults to (0, 0.9, -1.7) per
                finger.
        """
        self._closed = True  # until construction succeeded: close() must be safe
        self._sim: SimFinger | None = None
        self._cuboid: collision_objects.Cuboid | None = None
        if config is None:
            config = PlatformConfig()
        if not isinstance(config, PlatformConfig):
            raise TypeError(f"config must be a PlatformConfig, got {type(config).__name__}")
        integer(seed, "seed")
        if initial_object_pose is None:
            initial_object_pose = default_initial_object_pose()
        object_position = finite_vector(
            initial_object_pose.position, 3, "initial_object_pose.position"
        )
        object_orientation = unit_quaternion(
            initial_object_pose.orientation, "initial_object_pose.orientation"
        )
        if initial_robot_position is None:
            robot_position = DEFAULT_JOINT_POSITION.copy()
        else:
            robot_position = finite_vector(
                initial_robot_position, N_JOINTS, "initial_robot_position"
            )

        self.config = config
        self.time_step_s = float(config.time_step_s)
        self._camera = DelayedPoseCamera(config.camera, self.time_step_s, seed=int(seed))

        self._sim = SimFinger(
            finger_type="trifingerpro",
            time_step=self.time_step_s,
            enable_visualization=visualization,
        )
        self._closed = False
        sim = self._sim
        if not (
            np.allclose(sim.safety_kd, SAFETY_KD)
            and sim.max_motor_torque == MAX_MOTOR_TORQUE_NM
            and tuple(sim.tip_link_names) == TIP_LINK_NAMES
        ):
            raise RuntimeError(
                "trifinger_simulation's safety_kd / max_motor_torque / tip_link_names changed: "
                f"{sim.safety_kd.tolist()}, {sim.max_motor_torque}, {sim.tip_link_names}; "
                "update bt_manip.control.robot"
            )
        self.pybullet_client_id: int = sim._pybullet_client_id
        self.finger_id: int = sim.finger_id
        self.tip_link_indices: tuple[int, ...] = tuple(sim.pybullet_tip_link_indices)
        self.finger_urdf_path: str = sim.finger_urdf_path
        self.kinematics = sim.kinematics
        self._initial_robot_position = robot_position
        self._apply_finger_friction(config.fingertip_friction)

        self._cuboid = collision_objects.Cuboid(
            position=object_position,
            orientation=object_orientation,
            half_extents=np.array(cuboid.HALF_SIZE_M),
            mass=config.object_mass_kg,
            color_rgba=(0.6, 0.2, 0.2, 1.0) if visualization else None,
            pybullet_client_id=self.pybullet_client_id,
        )
        self.object_id: int = self._cuboid._object_id
        pybullet.changeDynamics(
            bodyUniqueId=self.object_id,
            linkIndex=-1,
            lateralFriction=config.object_friction,
            spinningFriction=config.object_spinning_friction,
            restitution=config.object_restitution,
            physicsClientId=self.pybullet_client_id,
        )
        self._settle(round(config.settle_time_s / self.time_step_s))
        position, orientation = self._true_pose_arrays()
        self._camera.reset(position, orientation)

    # ------------------------------------------------------------------ frontend interface

    def append_desired_action(self, action: Action) -> int:
        """Apply ``action`` for one time step (steps the physics) and return its time index t."""
        sim = self._require_open()
        t_next = sim._t + 1
        if self._camera.is_capture_step(t_next):
            position, orientation = pybullet.getBasePositionAndOrientation(
                self.object_id, physicsClientId=self.pybullet_client_id
            )
            self._camera.capture(t_next, position, orientation)
        return sim.append_desired_action(action)

    def get_robot_observation(self, t: int) -> Observation:
        """Joint ``position`` [rad], ``velocity`` [rad/s], applied ``torque`` [N·m] (9,) each, and
        ``tip_force`` (3,) push-sensor values in [0, 1].

        ``t`` is the current index (state before action t) or ``t + 1`` (state after it).
        """
        return self._require_open().get_observation(t)

    def camera_fault_report(self) -> dict[str, object]:
        """What the camera's fault model did so far (simulation only; see
        :mod:`bt_manip.sim.camera`): frames captured, outlier, flipped and dropped frame counts,
        and the dropout gaps begun, ``[start, end]`` [s]."""
        camera = self._camera
        return {
            "captured_frames": camera.captured_frames,
            "outlier_frames": camera.outlier_frames,
            "flipped_frames": camera.flipped_frames,
            "dropped_frames": camera.dropped_frames,
            "gaps_s": [list(gap) for gap in camera.gaps],
        }

    def get_camera_observation(self, t: int) -> CameraObservation:
        """The newest camera frame visible at time index ``t`` (current index or the next one).

        Its ``object_pose`` is delayed by ``config.camera.delay_s`` and refreshed at
        ``config.camera.rate_hz``; ``timestamp`` is the capture time [s].
        """
        sim = self._require_open()
        self._check_index(t, sim._t)
        if t == sim._t + 1:
            return self._camera.peek_observation_at(t)
        return self._camera.observation_at(t)

    def get_desired_action(self, t: int) -> Action:
        """The action as passed to :meth:`append_desired_action` at the current index ``t``."""
        return self._require_open().get_desired_action(t)

    def get_applied_action(self, t: int) -> Action:
        """The action actually applied at index ``t``: torques after PD, damping and clipping."""
        return self._require_open().get_applied_action(t)

    def get_timestamp_ms(self, t: int) -> float:
        """Simulation time of index ``t`` [ms] (``t * time_step_s * 1000``)."""
        return self._require_open().get_timestamp_ms(t)

    def get_current_timeindex(self) -> int:
        """Index of the last appended action (raises before the first one)."""
        return self._require_open().get_current_timeindex()

    def get_time_step(self) -> float:
        """Simulation time step [s] (as ``TriFingerPlatform.get_time_step``)."""
        return self.time_step_s

    # ------------------------------------------------------------------ simulation-only extras

    def get_true_object_pose(self) -> move_cuboid.Pose:
        """Current true cuboid pose (after the last step). For scoring only, never for control:
        the real robot has no such call."""
        position, orientation = self._true_pose_arrays()
        return move_cuboid.Pose(position=position, orientation=orientation)

    def get_true_object_velocity(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """True linear [m/s] and angular [rad/s] cuboid velocity, world frame (simulation only)."""
        self._require_open()
        linear, angular = pybullet.getBaseVelocity(
            self.object_id, physicsClientId=self.pybullet_client_id
        )
        return np.array(linear), np.array(angular)

    def get_tip_positions(self) -> NDArray[np.float64]:
        """(3, 3) current fingertip positions (``finger_tip_link_*`` frames), world frame [m]."""
        self._require_open()
        states = pybullet.getLinkStates(
            self.finger_id,
            self.tip_link_indices,
            computeForwardKinematics=True,
            physicsClientId=self.pybullet_client_id,
        )
        return np.array([state[4] for state in states])

    def set_object_pose(
        self,
        position: ArrayLike,
        orientation: ArrayLike,
        linear_velocity: ArrayLike = (0.0, 0.0, 0.0),
        angular_velocity: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        """Teleport the cuboid (simulation only; e.g. to inject a disturbance).

        Args:
            position: (3,) world frame [m].
            orientation: (4,) xyzw.
            linear_velocity: (3,) world frame [m/s].
            angular_velocity: (3,) world frame [rad/s].
        """
        self._require_open()
        pybullet.resetBasePositionAndOrientation(
            self.object_id,
            finite_vector(position, 3, "position").tolist(),
            unit_quaternion(orientation, "orientation").tolist(),
            physicsClientId=self.pybullet_client_id,
        )
        pybullet.resetBaseVelocity(
            self.object_id,
            finite_vector(linear_velocity, 3, "linear_velocity").tolist(),
            finite_vector(angular_velocity, 3, "angular_velocity").tolist(),
            physicsClientId=self.pybullet_client_id,
        )

    def apply_object_impulse(self, impulse: ArrayLike, point: ArrayLike | None = None) -> None:
        """Push the cuboid during the next time step (simulation only).

        Applies the force ``impulse / time_step_s`` for exactly one step, so the momentum change
        is ``impulse``.

        Args:
            impulse: (3,) linear impulse, world frame [N·s].
            point: (3,) point of application, world frame [m]; the cuboid centre by default.
        """
        self._require_open()
        impulse_vector = finite_vector(impulse, 3, "impulse")
        if point is None:
            point_vector = self._true_pose_arrays()[0]
        else:
            point_vector = finite_vector(point, 3, "point")
        pybullet.applyExternalForce(
            self.object_id,
            -1,
            (impulse_vector / self.time_step_s).tolist(),
            point_vector.tolist(),
            pybullet.WORLD_FRAME,
            physicsClientId=self.pybullet_client_id,
        )

    def get_finger_friction(self) -> list[float]:
        """Lateral friction of each colliding finger link as pybullet reports it."""
        self._require_open()
        return [
            pybullet.getDynamicsInfo(self.finger_id, link, physicsClientId=self.pybullet_client_id)[
                1
            ]
            for link in self._colliding_finger_links()
        ]

    # ------------------------------------------------------------------ lifetime

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    def close(self) -> None:
        """Remove the cuboid and disconnect this platform's pybullet client. Idempotent.

        pybullet reuses client ids, and ``collision_objects.Cuboid.__del__`` (and
        ``SimFinger.__del__``) act on whichever client holds their id *when they are garbage
        collected*. So the cuboid is removed while its client is still ours, and every object
        that would act in a destructor is pointed at client id -1 (never connected) first.
        """
        if self._closed:
            return
        self._closed = True
        sim = self._sim
        cuboid = self._cuboid
        if sim is None:
            return
        client = sim._pybullet_client_id
        if cuboid is not None:
            if pybullet.isConnected(client):
                pybullet.removeBody(cuboid._object_id, physicsClientId=client)
            cuboid._pybullet_client_id = -1
        table = getattr(sim, "_table_id", None)
        if isinstance(table, collision_objects.BaseCollisionObject):
            table._pybullet_client_id = -1
        if pybullet.isConnected(client):
            pybullet.disconnect(physicsClientId=client)
        sim._pybullet_client_id = -1
        self._cuboid = None

    def __enter__(self) -> CuboidPlatform:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __del__(self) -> None:
        # Runs before the SimFinger's own __del__, while the client id is still ours.
        if getattr(self, "_closed", True) is False:
            self.close()

    # ------------------------------------------------------------------ internals

    def _require_open(self) -> SimFinger:
        if self._closed or self._sim is None:
            raise RuntimeError("CuboidPlatform is closed")
        return self._sim

    @staticmethod
    def _check_index(t: int, current_t: int) -> None:
        if t < 0:
            raise ValueError(f"t must be >= 0, got {t}")
        if t not in (current_t, current_t + 1):
            raise ValueError(
                f"t must be the current time index {current_t} or the next one, got {t}"
            )

    def _colliding_finger_links(self) -> list[int]:
        sim = self._require_open()
        return sorted(set(sim.pybullet_link_indices) | set(sim.pybullet_tip_link_indices))

    def _apply_finger_friction(self, lateral_friction: float) -> None:
        # Unlike SimFinger.__set_pybullet_params, pass no maxJointVelocity: with it pybullet
        # 3.2.7 ignores the whole call.
        for link in self._colliding_finger_links():
            pybullet.changeDynamics(
                self.finger_id,
                link,
                lateralFriction=lateral_friction,
                physicsClientId=self.pybullet_client_id,
            )

    def _reset_robot(self) -> None:
        self._require_open().reset_finger_positions_and_velocities(self._initial_robot_position)

    def _settle(self, steps: int) -> None:
        """Let the cuboid fall onto / rest on the table while the fingers are held in place."""
        self._reset_robot()
        for _ in range(steps):
            pybullet.stepSimulation(physicsClientId=self.pybullet_client_id)
            self._reset_robot()
        pybullet.resetBaseVelocity(
            self.object_id,
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            physicsClientId=self.pybullet_client_id,
        )

    def _true_pose_arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        position, orientation = pybullet.getBasePositionAndOrientation(
            self.object_id, physicsClientId=self.pybullet_client_id
        )
        return np.array(position), np.array(orientation)
