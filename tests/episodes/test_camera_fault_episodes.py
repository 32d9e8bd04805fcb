"""Short simulated episodes under each camera fault: no false drop, and the estimate the tree
sees stays within a bound of the true pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bt_manip import run_episode
from bt_manip.control.estimation import ObjectPoseEstimator
from bt_manip.sim.faults import FaultConfig

NOISE = {"pose_noise_m": 0.002, "pose_noise_rad": math.radians(2)}
# Rates above the defaults so that every fault happens several times in 8 s.
FAULTS = {
    "outliers": {"camera_outlier_rate": 0.2},
    "flips": {"camera_flip_rate": 0.1},
    "dropouts": {"camera_dropout_max_gap_s": 0.5, "camera_dropout_period_s": 1.5},
}


@pytest.mark.parametrize("name", sorted(FAULTS))
def test_a_held_cuboid_is_not_dropped_and_stays_estimated_under_the_fault(name, monkeypatch):
    fused: list[tuple[float, np.ndarray]] = []
    update = ObjectPoseEstimator.update

    def recording_update(self, camera_observation, t_now_s, motion=None):
        new = update(self, camera_observation, t_now_s, motion)
        if new:
            fused.append((self.timestamp, self.position))
        return new

    monkeypatch.setattr(ObjectPoseEstimator, "update", recording_update)
    result = run_episode(
        level=2, seed=4, duration_s=8.0, faults=FaultConfig(**NOISE, **FAULTS[name])
    )
    camera = result.metadata["faults"]["camera"]
    happened = {
        "outliers": "outlier_frames",
        "flips": "flipped_frames",
        "dropouts": "dropped_frames",
    }
    assert camera[happened[name]] >= 3, camera
    assert result.error is None and result.tree_status == "RUNNING"
    reasons = {entry.reason for entry in result.timeline if entry.reason}
    assert "object_dropped" not in reasons, result.timeline
    # Estimate against the true pose at the frame's capture time (object_position[i] is the
    # pose after step i, the frame of index t shows the pose before step t).
    errors = [
        np.linalg.norm(position - result.object_position[max(round(stamp * 1000) - 1, 0)])
        for stamp, position in fused
    ]
    assert max(errors) < 0.015, max(errors)
    # ... and the cuboid is held at the goal at the end (level 2: (0, 0, 0.06)).
    final = np.asarray(result.final_pose["position"])
    assert np.linalg.norm(final - np.array([0.0, 0.0, 0.06])) < 0.005
