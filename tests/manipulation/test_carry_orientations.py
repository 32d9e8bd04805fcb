"""The orientations a carry may end in: level 1 first tries the long axis on a world axis."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bt_manip.manipulation import carry_orientations
from bt_manip.manipulation.carry import CARRY_YAWS_RAD, world_axis_yaw
from bt_manip.task import cuboid


def _lying(yaw_deg: float, face_x_up: bool = False) -> np.ndarray:
    """A cuboid lying on the table (object z up, or object x up) turned by ``yaw_deg``."""
    tilt = Rotation.from_euler("y", 90, degrees=True) if face_x_up else Rotation.identity()
    return (Rotation.from_euler("z", yaw_deg, degrees=True) * tilt).as_quat()


@pytest.mark.parametrize("yaw_deg", [0.0, 20.0, 44.0, 46.0, 100.0, -170.0, 135.0])
@pytest.mark.parametrize("face_x_up", [False, True])
def test_level1_first_candidate_puts_the_long_axis_on_a_world_axis(
    yaw_deg: float, face_x_up: bool
) -> None:
    start = _lying(yaw_deg, face_x_up)
    first = carry_orientations(start, start, level=1)[0]
    axis = cuboid.long_axis(first)
    assert max(abs(axis[0]), abs(axis[1])) == pytest.approx(1.0, abs=1e-9)
    # Only a turn about the vertical, and never more than 45 deg of it.
    turn = Rotation.from_quat(first) * Rotation.from_quat(start).inv()
    assert abs(turn.as_rotvec()[:2]).max() < 1e-9
    assert turn.magnitude() <= math.pi / 4 + 1e-9
    assert cuboid.long_axis(first)[2] == pytest.approx(cuboid.long_axis(start)[2], abs=1e-9)


def test_world_axis_yaw_is_zero_on_an_axis_and_for_a_standing_cuboid() -> None:
    assert world_axis_yaw(_lying(90.0)) == pytest.approx(0.0, abs=1e-12)
    standing = Rotation.from_euler("x", 90, degrees=True).as_quat()  # long axis (object y) up
    assert world_axis_yaw(standing) == 0.0


def test_other_levels_keep_their_candidates() -> None:
    start = _lying(30.0)
    for level in (2, 3, None):
        candidates = carry_orientations(start, start, level=level)
        assert len(candidates) == len(CARRY_YAWS_RAD)
        assert np.allclose(np.abs(candidates[0] @ start), 1.0)  # the current one first
    level1 = carry_orientations(start, start, level=1)
    assert len(level1) == len(CARRY_YAWS_RAD) + 1
    assert np.allclose(np.abs(level1[1] @ start), 1.0)  # then the current one
