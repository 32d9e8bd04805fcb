"""Determinism (same seed, same score and trajectory, bit for bit), wall-clock independence,
fault values drawn from the seed, and ``bt-manip check``."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from bt_manip.cli.fault_options import parse_drop_at, parse_pose_noise
from bt_manip.cli.main import main
from bt_manip.control.robot import DEFAULT_JOINT_POSITION
from bt_manip.episodes.check import check_run
from bt_manip.episodes.run_dir import RESULT_FILE, TRAJECTORY_FILE
from bt_manip.sim.faults import FaultConfig

ARRAYS = ("object_position", "object_orientation", "torque", "joint_position", "joint_velocity")
FAULT_FLAGS = [
    "--pose-noise", "2,2",
    "--friction-range", "0.4,0.6",
    "--mass-range", "0.014,0.02",
    "--drop-at", "0.3,0.5",
    "--camera-faults", "--camera-outliers", "20", "--camera-flips", "20",
]  # fmt: skip


def test_same_seed_same_score_bit_for_bit_in_separate_processes(tmp_path):
    """Two processes at once, level 4 (orientation scored), every fault on."""
    outs = [tmp_path / "a", tmp_path / "b"]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "bt_manip.cli.main", "run", "--level", "4", "--seed", "11"]
            + ["--duration", "0.8", "--out", str(out), *FAULT_FLAGS],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for out in outs
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=240)
        assert proc.returncode == 0, err
    results = [json.loads((out / RESULT_FILE).read_text()) for out in outs]
    assert results[0]["score"] == results[1]["score"]  # exact float equality
    assert results[0]["score"] != 0.0 and results[0]["steps"] == 800
    assert results[0]["faults"] == results[1]["faults"]
    assert results[0]["faults"]["drop"]["fired_at_s"] is not None
    trajectories = [np.load(out / TRAJECTORY_FILE) for out in outs]
    for key in ARRAYS:
        a, b = trajectories[0][key], trajectories[1][key]
        assert a.shape == b.shape and a.shape[0] == 800, key
        assert a.tobytes() == b.tobytes(), key
    # the runner clips every torque: the check must agree; all three checks are reported
    report = check_run(outs[0])
    assert [c.name for c in report.checks] == ["torque", "joint_position", "joint_velocity"]
    assert report.checks[0].ok is True
    assert main(["check", str(outs[0])]) == (0 if report.ok else 1)


def test_wall_clock_never_decides_anything(monkeypatch):
    """A short real episode gives the same numbers when the wall clock jumps around wildly."""
    from bt_manip.episodes.episode import run_episode

    def run():
        return run_episode(level=3, seed=5, duration_s=0.3, faults=FaultConfig(drop_at_s=0.1))

    clean = run()
    rng = np.random.default_rng(0)
    for name in ("time", "perf_counter", "monotonic", "process_time"):
        monkeypatch.setattr(time, name, lambda: float(rng.uniform(0.0, 1e6)))
    monkeypatch.setattr(time, "sleep", lambda seconds: None)
    jumpy = run()
    monkeypatch.undo()
    assert clean.score == jumpy.score and clean.steps == jumpy.steps == 300
    assert clean.torque.tobytes() == jumpy.torque.tobytes()
    assert clean.object_position.tobytes() == jumpy.object_position.tobytes()
    assert [e.to_dict() for e in clean.timeline] == [e.to_dict() for e in jumpy.timeline]


def test_fault_values_come_from_the_seed_only():
    config = FaultConfig(
        pose_noise_m=0.002,
        pose_noise_rad=math.radians(2),
        drop_at_s=(2.0, 10.0),
        friction_range=(0.3, 0.7),
        mass_range_kg=(0.012, 0.024),
    )
    a, b, other = config.realise(4), config.realise(4), config.realise(5)
    assert a == b and a != other
    assert 0.3 <= a.fingertip_friction <= 0.7 and 0.012 <= a.object_mass_kg <= 0.024
    assert 2.0 <= a.drop_at_s <= 10.0
    # enabling one fault does not shift the values drawn for another
    only_mass = FaultConfig(mass_range_kg=(0.012, 0.024)).realise(4)
    assert only_mass.object_mass_kg == a.object_mass_kg and only_mass.fingertip_friction == 0.5
    platform_config = a.platform_config()
    assert platform_config.camera.position_noise_m == 0.002
    assert platform_config.fingertip_friction == a.fingertip_friction
    assert platform_config.object_friction == 1.0
    impulse = a.knock_impulse()
    assert impulse[2] == pytest.approx(-a.object_mass_kg * 0.2)
    assert np.hypot(*impulse[:2]) == pytest.approx(a.object_mass_kg * 0.5)
    assert parse_pose_noise("2,2") == (0.002, math.radians(2))
    assert parse_drop_at("3.5") == 3.5 and parse_drop_at("2,10") == (2.0, 10.0)


def write_npz(path, torque, q, dq=None):
    arrays = {"torque": torque, "joint_position": q}
    if dq is not None:
        arrays["joint_velocity"] = dq
    np.savez(path / TRAJECTORY_FILE, object_position=np.zeros((len(torque), 3)), **arrays)


def test_check_reports_limit_violations_with_their_place(tmp_path, capsys):
    n = 50
    q = np.tile(DEFAULT_JOINT_POSITION, (n, 1))
    torque = np.full((n, 9), 0.2)
    write_npz(tmp_path, torque, q, np.zeros((n, 9)))
    report = check_run(tmp_path)
    assert report.ok and report.steps == n
    assert main(["check", str(tmp_path)]) == 0
    assert "torque          OK" in capsys.readouterr().out
    # over the torque limit and below joint 1's lower limit (0.0) at step 17
    torque[3, 2] = -0.45
    q[17, 1] = -0.02
    write_npz(tmp_path, torque, q)
    report = check_run(tmp_path)
    by_name = {c.name: c for c in report.checks}
    assert not by_name["torque"].ok and "step 3 joint 2: -0.4500" in by_name["torque"].detail
    assert not by_name["joint_position"].ok
    assert "by up to 0.0200 rad" in by_name["joint_position"].detail
    assert "step 17 joint 1" in by_name["joint_position"].detail
    assert by_name["joint_velocity"].ok is None  # not in this file: skipped, not failed
    assert main(["check", str(tmp_path)]) == 1
    captured = capsys.readouterr()
    assert "torque          FAIL" in captured.out
    assert captured.err.splitlines() == [
        f"bt-manip: error: {tmp_path / TRAJECTORY_FILE}: limits not respected: torque, "
        "joint_position"
    ]
    # older files without joint positions cannot pass; missing files are one clear line
    np.savez(tmp_path / TRAJECTORY_FILE, torque=torque)
    assert not check_run(tmp_path).ok
    assert main(["check", str(tmp_path / "nowhere")]) == 1
    assert "no such file" in capsys.readouterr().err
