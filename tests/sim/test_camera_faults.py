"""The camera's fault model (outliers, symmetry flips, dropouts): each is produced at its
configured rate and size, seeded, and the estimator stays with the truth under it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bt_manip.control.estimation import ObjectPoseEstimator
from bt_manip.sim.camera import CameraModel, DelayedPoseCamera

DT = 0.001
FRAMES = 20_000  # 2000 s at 10 Hz
TRUE_POSITION = np.array([0.03, -0.02, 0.06])
TRUE_ORIENTATION = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_quat()


def _frames(model: CameraModel, seed: int = 5, frames: int = FRAMES):
    """Capture ``frames`` frames of a cuboid at rest; return the camera and each visible frame
    (one per capture, read just after its delay)."""
    camera = DelayedPoseCamera(model, DT, seed=seed)
    camera.reset(TRUE_POSITION, TRUE_ORIENTATION)
    seen = []
    for k in range(1, frames + 1):
        t = k * camera.period_steps
        camera.capture(t, TRUE_POSITION, TRUE_ORIENTATION)
        seen.append(camera.observation_at(t + camera.delay_steps).object_pose)
    return camera, seen


def _errors(seen):
    position = np.array([np.linalg.norm(p.position - TRUE_POSITION) for p in seen])
    relative = [Rotation.from_quat(TRUE_ORIENTATION).inv() * Rotation.from_quat(p.orientation)
                for p in seen]  # fmt: skip
    return position, relative


def _within_binomial(count: int, total: int, rate: float) -> bool:
    sigma = math.sqrt(total * rate * (1.0 - rate))
    return abs(count - total * rate) <= 5.0 * sigma


def test_outliers_come_at_their_rate_and_within_their_size():
    model = CameraModel(outlier_rate=0.03, outlier_max_position_m=0.03,
                        outlier_max_orientation_rad=math.radians(30))  # fmt: skip
    camera, seen = _frames(model)
    position, relative = _errors(seen)
    angle = np.degrees([r.magnitude() for r in relative])
    off = (position > 1e-9) | (angle > 1e-6)
    assert camera.captured_frames == FRAMES and camera.outlier_frames == int(off.sum())
    assert _within_binomial(camera.outlier_frames, FRAMES, 0.03), camera.outlier_frames
    assert position.max() <= 0.03 + 1e-12 and angle.max() <= 30.0 + 1e-9
    # sizes uniform in [0, max]: the largest come close to the bound, the mean near half of it
    assert position.max() > 0.029 and angle.max() > 29.0
    assert position[off].mean() == pytest.approx(0.015, rel=0.1)
    assert angle[off].mean() == pytest.approx(15.0, rel=0.1)


def test_flips_are_half_turns_about_a_short_axis_at_their_rate():
    camera, seen = _frames(CameraModel(flip_rate=0.02))
    position, relative = _errors(seen)
    assert position.max() < 1e-12  # a flip leaves the position alone
    flipped = [r for r in relative if r.magnitude() > 1e-6]
    assert len(flipped) == camera.flipped_frames
    assert _within_binomial(len(flipped), FRAMES, 0.02), len(flipped)
    axes = np.array([np.abs(r.as_rotvec()) / r.magnitude() for r in flipped])
    assert all(r.magnitude() == pytest.approx(math.pi) for r in flipped)
    about_x = np.isclose(axes[:, 0], 1.0)
    about_z = np.isclose(axes[:, 2], 1.0)
    assert (about_x | about_z).all()  # never about the long axis (object y)
    assert 0.4 < about_x.mean() < 0.6
    # consecutive flips are as rare as independent draws make them (intermittent, not
    # persistent)
    runs = sum(
        1 for a, b in zip(relative, relative[1:], strict=False)
        if a.magnitude() > 1 and b.magnitude() > 1
    )  # fmt: skip
    assert runs <= 5.0 * FRAMES * 0.02**2 + 3


def test_dropouts_have_their_length_and_period_and_lose_frames():
    model = CameraModel(dropout_max_gap_s=0.5, dropout_period_s=10.0)
    camera = DelayedPoseCamera(model, DT, seed=9)
    camera.reset(TRUE_POSITION, TRUE_ORIENTATION)
    stamps = []
    for k in range(1, FRAMES + 1):
        t = k * camera.period_steps
        camera.capture(t, TRUE_POSITION, TRUE_ORIENTATION)
        stamps.append(camera.observation_at(t + camera.delay_steps).timestamp)
    gaps = np.array(camera.gaps)
    lengths = gaps[:, 1] - gaps[:, 0]
    assert len(gaps) == pytest.approx(FRAMES * 0.1 / 10.25, rel=0.15)  # ~ 195 gaps in 2000 s
    assert lengths.max() <= 0.5 and lengths.max() > 0.49
    assert lengths.mean() == pytest.approx(0.25, rel=0.1)
    between = gaps[1:, 0] - gaps[:-1, 1]
    assert between.mean() == pytest.approx(10.0, rel=0.15)
    # the controller sees no new frame for at most the longest gap plus one period
    jumps = np.diff(np.unique(stamps))
    assert jumps.max() <= 0.6 + 1e-9 and jumps.max() > 0.5
    lost = int(round(np.sum(np.round(jumps / 0.1) - 1)))
    assert lost == camera.dropped_frames and camera.dropped_frames > 0


def test_faults_are_seeded_and_independent_of_each_other():
    noisy = CameraModel(position_noise_m=0.002, orientation_noise_rad=math.radians(2))
    with_flips = CameraModel(position_noise_m=0.002, orientation_noise_rad=math.radians(2),
                             flip_rate=0.02)  # fmt: skip
    _, a = _frames(noisy, seed=3, frames=500)
    _, b = _frames(with_flips, seed=3, frames=500)
    _, c = _frames(with_flips, seed=3, frames=500)
    assert all(np.array_equal(p.position, q.position) for p, q in zip(a, b, strict=True))
    assert all(np.array_equal(p.orientation, q.orientation) for p, q in zip(b, c, strict=True))
    differ = [not np.allclose(p.orientation, q.orientation) for p, q in zip(a, b, strict=True)]
    assert 0 < sum(differ) < 30


@pytest.mark.parametrize(
    "fault",
    [
        {"outlier_rate": 0.03},
        {"flip_rate": 0.02},
        {"dropout_max_gap_s": 0.5},
        {"outlier_rate": 0.03, "flip_rate": 0.02, "dropout_max_gap_s": 0.5},
    ],
)
def test_estimator_stays_with_the_truth_under_each_fault(fault):
    """A cuboid moving slowly (2 cm/s, 0.3 rad/s about z) for 600 s under 2 mm / 2 deg noise
    and the fault: the estimate stays within 15 mm / 15 deg of the truth (an outlier inside the
    20 mm / 35 deg gate is fused: alpha 0.4 of up to 20 mm, plus noise), well inside the 20 mm
    drop distance; the long axis never turns round, and a dropout never re-initialises the
    filter. Without outliers the bound is 8 mm / 8 deg."""
    model = CameraModel(position_noise_m=0.002, orientation_noise_rad=math.radians(2), **fault)
    camera = DelayedPoseCamera(model, DT, seed=21)
    estimator = ObjectPoseEstimator()

    def truth(time_s: float):
        phase = 0.2 * time_s
        position = TRUE_POSITION + 0.1 * np.array([math.sin(phase), math.cos(phase) - 1, 0]) * 0.5
        orientation = Rotation.from_euler("z", 0.3 * time_s) * Rotation.from_quat(TRUE_ORIENTATION)
        return position, orientation

    camera.reset(*(lambda p, r: (p, r.as_quat()))(*truth(0.0)))
    worst_position = worst_angle = 0.0
    for k in range(1, 6001):
        t = k * camera.period_steps
        position, rotation = truth(t * DT)
        camera.capture(t, position, rotation.as_quat())
        now = t + camera.delay_steps
        if estimator.update(camera.observation_at(now), now * DT):
            true_position, true_rotation = truth(estimator.timestamp)
            error = np.linalg.norm(estimator.position - true_position)
            angle = (Rotation.from_quat(estimator.orientation) * true_rotation.inv()).magnitude()
            if k > 10:
                worst_position = max(worst_position, error)
                worst_angle = max(worst_angle, math.degrees(angle))
    bound = 15.0 if "outlier_rate" in fault else 8.0
    assert worst_position < bound / 1000.0, worst_position
    assert worst_angle < bound, worst_angle
    assert estimator.reinitialisations == 0
    if "flip_rate" in fault:
        assert camera.flipped_frames > 60 and estimator.rejected_frames >= camera.flipped_frames


def test_camera_fault_sizes_are_validated():
    with pytest.raises(ValueError, match="CameraModel.outlier_rate"):
        CameraModel(outlier_rate=1.5)
    with pytest.raises(ValueError, match="CameraModel.dropout_period_s"):
        CameraModel(dropout_period_s=0.0)
    with pytest.raises(ValueError, match="CameraModel.flip_rate"):
        CameraModel(flip_rate=-0.1)
