"""``--camera-outliers``, ``--camera-dropouts``, ``--camera-flips``, ``--camera-faults``: parsed
into the FaultConfig the camera model reads."""

import argparse
import math

import pytest

from bt_manip.cli import fault_options


def _config(*argv: str):
    parser = argparse.ArgumentParser()
    fault_options.add_arguments(parser)
    return fault_options.from_args(parser.parse_args(list(argv)))


def test_camera_faults_shorthand_gives_the_defaults():
    config = _config("--camera-faults")
    assert config.camera_outlier_rate == pytest.approx(0.03)
    assert config.camera_outlier_max_m == pytest.approx(0.03)
    assert config.camera_outlier_max_rad == pytest.approx(math.radians(30))
    assert config.camera_dropout_max_gap_s == pytest.approx(0.5)
    assert config.camera_dropout_period_s == pytest.approx(10.0)
    assert config.camera_flip_rate == pytest.approx(0.02)
    assert config.pose_noise_m == 0.0


def test_each_size_is_an_option_and_overrides_the_shorthand():
    config = _config(
        "--camera-faults", "--camera-outliers", "5,10,20", "--camera-dropouts", "1,4",
        "--camera-flips", "0",
    )  # fmt: skip
    assert config.camera_outlier_rate == pytest.approx(0.05)
    assert config.camera_outlier_max_m == pytest.approx(0.01)
    assert config.camera_outlier_max_rad == pytest.approx(math.radians(20))
    assert (config.camera_dropout_max_gap_s, config.camera_dropout_period_s) == (1.0, 4.0)
    assert config.camera_flip_rate == 0.0
    alone = _config("--camera-dropouts", "0.3")
    assert alone.camera_dropout_period_s == 10.0 and alone.camera_outlier_rate == 0.0
    assert _config() is None


def test_camera_faults_reach_the_platform_camera():
    camera = _config("--camera-faults").realise(seed=1).platform_config().camera
    assert (camera.outlier_rate, camera.flip_rate, camera.dropout_max_gap_s) == (0.03, 0.02, 0.5)
