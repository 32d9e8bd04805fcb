"""Planning-time collision queries between the TriFingerPro links and the cuboid.

A :class:`FingerCollisionChecker` keeps its own headless pybullet client with the robot (from
``robot-properties-fingers``, the same URDF and meshes the simulator uses) and a box of the
cuboid's size, so grasp planning can ask "does any finger link come within ``d`` of the cuboid,
or of another finger, in this configuration?" without touching the running simulation.

Frames: world frame of the simulator (arena centre on the table, z up); quaternions xyzw.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pybullet
from numpy.typing import NDArray

from bt_manip.control.kinematics import trifingerpro_urdf_path
from bt_manip.task import cuboid

_LINK_PREFIXES = ("finger_upper_link", "finger_middle_link", "finger_lower_link", "finger_tip_link")
_FINGER_SUFFIXES = ("0", "120", "240")
FINGER_PAIRS = ((0, 1), (0, 2), (1, 2))
"""The pairs of fingers :meth:`FingerCollisionChecker.finger_clearance` reports, in its order."""


class FingerCollisionChecker:
    """Distances between each finger's links and the cuboid, and between the fingers, in a
    private pybullet client.

    Use as a context manager or call :meth:`close`; the client is disconnected then.
    """

    def __init__(self) -> None:
        self._client = pybullet.connect(pybullet.DIRECT)
        client = self._client
        self._robot = pybullet.loadURDF(
            str(trifingerpro_urdf_path()), useFixedBase=1, physicsClientId=client
        )
        shape = pybullet.createCollisionShape(
            pybullet.GEOM_BOX, halfExtents=list(cuboid.HALF_SIZE_M), physicsClientId=client
        )
        self._box = pybullet.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=shape, physicsClientId=client
        )
        names = {}
        self._joints = []
        for index in range(pybullet.getNumJoints(self._robot, physicsClientId=client)):
            info = pybullet.getJointInfo(self._robot, index, physicsClientId=client)
            names[info[12].decode()] = index
            if info[2] == pybullet.JOINT_REVOLUTE:
                self._joints.append(index)
        if len(self._joints) != 9:
            raise RuntimeError(f"expected 9 revolute joints in the URDF, found {len(self._joints)}")
        self._finger_links = tuple(
            tuple(names[f"{prefix}_{suffix}"] for prefix in _LINK_PREFIXES)
            for suffix in _FINGER_SUFFIXES
        )
        # Where a link's distance to the cuboid goes in clearance()'s (3, 2) result.
        self._clearance_cell = {
            link: (finger, 1 if index == len(links) - 1 else 0)
            for finger, links in enumerate(self._finger_links)
            for index, link in enumerate(links)
        }

    def clearance(
        self,
        q: NDArray[np.float64],
        object_position: NDArray[np.float64],
        object_orientation: NDArray[np.float64],
        max_distance_m: float = 0.05,
    ) -> NDArray[np.float64]:
        """Smallest distances [m] from each finger to the cuboid (negative = overlap).

        Returns:
            (3, 2): per finger, column 0 the arm links (upper, middle, lower), column 1 the tip
            link (the tip sphere and the neck above it).

        Args:
            q: (9,) joint positions [rad].
            object_position: cuboid centre, world frame [m].
            object_orientation: cuboid orientation, xyzw.
            max_distance_m: distances beyond this are reported as this value [m].
        """
        client = self._client
        self._set_joints(q)
        pybullet.resetBasePositionAndOrientation(
            self._box, list(object_position), list(object_orientation), physicsClientId=client
        )
        result = np.full((3, 2), max_distance_m)
        # One query for all the robot's links (the same distances as one per link, fewer
        # calls); links other than the fingers' four are left out.
        cells = self._clearance_cell
        for point in pybullet.getClosestPoints(
            self._robot, self._box, max_distance_m, physicsClientId=client
        ):
            cell = cells.get(point[3])
            if cell is not None and point[8] < result[cell]:
                result[cell] = point[8]
        return result

    def finger_clearance(
        self, q: NDArray[np.float64], max_distance_m: float = 0.02
    ) -> NDArray[np.float64]:
        """Smallest distance [m] between any link of one finger and any link of another
        (negative = overlap), for each pair of :data:`FINGER_PAIRS`.

        All four links count (upper, middle, lower, tip): at some joint positions a tip reaches
        the upper link of the next finger. Where the cuboid's long axis stands steeply, the two
        paired fingertips are stacked one above the other, and the upper finger's lower link can
        come down onto the other's tip: a grasp planned there cannot be tracked.

        Args:
            q: (9,) joint positions [rad].
            max_distance_m: distances beyond this are reported as this value [m].

        Returns:
            (3,) per pair of fingers (0-1, 0-2, 1-2).
        """
        client = self._client
        self._set_joints(q)
        result = np.full(len(FINGER_PAIRS), max_distance_m)
        for index, (first, second) in enumerate(FINGER_PAIRS):
            for link in self._finger_links[first]:
                for other in self._finger_links[second]:
                    points = pybullet.getClosestPoints(
                        self._robot,
                        self._robot,
                        max_distance_m,
                        link,
                        other,
                        physicsClientId=client,
                    )
                    for point in points:
                        result[index] = min(result[index], point[8])
        return result

    def _set_joints(self, q: NDArray[np.float64]) -> None:
        pybullet.resetJointStatesMultiDof(
            self._robot,
            self._joints,
            [[float(value)] for value in np.asarray(q, dtype=float).reshape(len(self._joints))],
            physicsClientId=self._client,
        )

    def close(self) -> None:
        """Disconnect the private client (safe to call twice)."""
        if self._client is not None and pybullet.isConnected(self._client):
            pybullet.disconnect(self._client)
        self._client = None  # type: ignore[assignment]

    def __enter__(self) -> FingerCollisionChecker:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown
            self.close()
