"""The cuboid's signed surface distance: hand-computed cases and its definition."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bt_manip.task import cuboid


def test_surface_distance_of_points_on_the_axes_and_corners() -> None:
    position = np.array([0.1, -0.05, 0.2])
    identity = np.array([0.0, 0.0, 0.0, 1.0])
    local = np.array(
        [
            [0.0, 0.0, 0.0],  # centre: 1 cm inside (the short half-size)
            [0.013, 0.0, 0.0],  # 3 mm off the +x face
            [0.0, 0.04, 0.0],  # on the +y end face
            [0.0, -0.035, 0.0],  # 5 mm inside, nearest face the -y end
            [0.013, 0.044, 0.0],  # beyond the edge: sqrt(3^2 + 4^2) = 5 mm
        ]
    )
    expected = np.array([-0.01, 0.003, 0.0, -0.005, 0.005])
    np.testing.assert_allclose(
        cuboid.surface_distance(local + position, position, identity), expected, atol=1e-12
    )
    # The same points carried along with a turned cuboid keep their distances.
    turn = Rotation.from_euler("xyz", [0.3, -1.1, 2.0])
    np.testing.assert_allclose(
        cuboid.surface_distance(turn.apply(local) + position, position, turn.as_quat()),
        expected,
        atol=1e-12,
    )


def test_surface_distance_equals_the_distance_to_the_nearest_box_point() -> None:
    """Random poses and points against the definition: outside, the distance to the nearest
    point of the box (the point clipped to the box in the object frame, scipy's rotation);
    inside, minus the distance to the nearest face."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        position = rng.uniform(-0.1, 0.1, 3)
        turn = Rotation.random(random_state=rng)
        point = position + rng.uniform(-0.06, 0.06, 3)
        local = turn.inv().apply(point - position)
        nearest = np.clip(local, -cuboid.HALF_SIZE_M, cuboid.HALF_SIZE_M)
        if np.all(np.abs(local) <= cuboid.HALF_SIZE_M):
            expected = -float(np.min(cuboid.HALF_SIZE_M - np.abs(local)))
        else:
            expected = float(np.linalg.norm(local - nearest))
        distance = float(cuboid.surface_distance(point, position, turn.as_quat()))
        assert abs(distance - expected) < 1e-12, (distance, expected)
