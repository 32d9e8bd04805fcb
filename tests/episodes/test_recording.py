"""Telemetry and Rerun recordings: bit-identical episodes with telemetry on, telemetry.npz keys,
an .rrd read back with the SDK (entities, timeline), `bt-manip view` without a display, and the
one-line hint when rerun-sdk is missing."""

from __future__ import annotations

import builtins
import json

import numpy as np
import pytest

from bt_manip.cli.main import main
from bt_manip.episodes.episode import run
from bt_manip.episodes.telemetry import KEYS, Telemetry, read_telemetry

DURATION_S = 0.6


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One level-4 episode through the CLI with --rerun, and the same one without."""
    root = tmp_path_factory.mktemp("recording")
    with_rerun, plain = root / "with", root / "plain"
    rrd = root / "episode.rrd"
    common = ["run", "--level", "4", "--seed", "5", "--duration", str(DURATION_S)]
    assert main([*common, "--out", str(with_rerun), "--rerun", str(rrd)]) == 0
    assert main([*common, "--out", str(plain)]) == 0
    return with_rerun, plain, rrd


def test_telemetry_leaves_the_episode_bit_identical(recorded):
    with_rerun, plain, _ = recorded
    a = json.loads((with_rerun / "result.json").read_text())
    b = json.loads((plain / "result.json").read_text())
    assert a["score"] == b["score"] and a["score"] != 0.0  # exact float equality
    assert a["final_pose"] == b["final_pose"]
    ta, tb = np.load(with_rerun / "trajectory.npz"), np.load(plain / "trajectory.npz")
    for key in ("object_position", "torque", "joint_position", "joint_velocity"):
        assert ta[key].tobytes() == tb[key].tobytes(), key
    assert not (plain / "telemetry.npz").exists()


def test_telemetry_npz_has_the_documented_keys_at_100_hz(recorded):
    with_rerun, _, _ = recorded
    data = read_telemetry(with_rerun / "telemetry.npz")
    assert set(KEYS) <= set(data)
    n = round(DURATION_S * 100)
    assert data["t"].shape == (n,) and float(data["sample_period_s"]) == pytest.approx(0.01)
    np.testing.assert_allclose(data["t"], np.arange(n) * 0.01)
    assert data["tip_position"].shape == (n, 3, 3) and data["tip_force"].shape == (n, 3, 3)
    # tips where the robot's joints put them (forward kinematics of the logged joint state)
    from bt_manip.control.kinematics import TriFingerKinematics

    trajectory = np.load(with_rerun / "trajectory.npz")
    step = int(data["step"][10])
    q = trajectory["joint_position"][step - 1]  # the observation the step's torques used
    np.testing.assert_allclose(
        data["tip_position"][10], TriFingerKinematics().tip_positions(q), atol=1e-12
    )
    # the running score ends close to the episode's (it lacks the last sample's few steps)
    result = json.loads((with_rerun / "result.json").read_text())
    assert data["score"][0] == 0.0
    assert result["score"] <= data["score"][-1] < 0.0
    assert np.isfinite(data["estimate_position"][-1]).all()  # the camera was fused by then


def test_rrd_reads_back_with_the_entities_over_the_episode(recorded):
    from bt_manip.episodes.recording import rrd_entities

    _, _, rrd = recorded
    spans = rrd_entities(rrd)
    links = [p for p in spans if p.startswith("/world/robot/trifingerpro/visual_geometries/")]
    assert {p.split("/")[-2] for p in links} >= {
        f"finger_{part}_link_{angle}"
        for part in ("upper", "middle", "lower", "tip")
        for angle in (0, 120, 240)
    }
    joints = [p for p in spans if p.startswith("/world/robot/joints/")]
    assert len(joints) == 9
    for entity in (
        "/world/cuboid",
        "/world/estimate",
        "/world/tips",
        "/world/targets",
        "/world/forces",
        "/tree/log",
        "/errors/xy_mm",
        "/errors/z_mm",
        "/errors/axis_deg",
        "/score",
        "/torque/finger_0/upper",
        "/torque/finger_240/lower",
        *joints,
    ):
        assert entity in spans, entity
        low, high = spans[entity]
        assert low <= 0.011 and high >= DURATION_S - 0.011, (entity, spans[entity])
    assert "/world/goal" in spans  # static


def test_view_writes_the_same_recording_from_a_run_without_telemetry(recorded, tmp_path):
    from bt_manip.episodes.recording import rrd_entities

    _, plain, _ = recorded
    rrd = tmp_path / "plain.rrd"
    assert main(["view", str(plain), "--rrd", str(rrd)]) == 0
    spans = rrd_entities(rrd)
    for entity in ("/world/cuboid", "/world/tips", "/score", "/tree/log"):
        assert spans[entity] is not None and spans[entity][1] >= DURATION_S - 0.011
    assert "/world/forces" not in spans  # only telemetry knows the commanded forces


def test_view_without_display_says_how_to_open_it(recorded, monkeypatch, capsys):
    _, plain, _ = recorded
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(plain)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rrd FILE.rrd" in err[0] and "--serve" in err[0]


def test_bad_view_inputs_are_one_line_errors(tmp_path, capsys):
    assert main(["view", str(tmp_path / "missing")]) == 1
    assert "not a run directory" in capsys.readouterr().err
    assert main(["view", str(tmp_path), "--rrd", "out.txt"]) == 1
    assert "must end in .rrd" in capsys.readouterr().err


def test_missing_rerun_sdk_gives_the_install_line(tmp_path, monkeypatch, capsys):
    real_import = builtins.__import__

    def no_rerun(name, *args, **kwargs):
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError("No module named 'rerun'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rerun)
    argv = ["run", "--level", "1", "--duration", "0.1", "--out", str(tmp_path / "r")]
    assert main([*argv, "--rerun", str(tmp_path / "x.rrd")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install -e '.[viz]'" in err[0]
    assert not (tmp_path / "r").exists()  # refused before the episode ran


def test_telemetry_rejects_bad_settings():
    with pytest.raises(ValueError, match="every_steps"):
        Telemetry(every_steps=0)


def test_run_api_writes_telemetry_beside_the_trajectory(tmp_path):
    result = run(level=1, seed=2, duration_s=0.05, out=tmp_path, telemetry=Telemetry(5))
    data = read_telemetry(tmp_path / "telemetry.npz")
    assert len(data["t"]) == 10 and result.steps == 50


def test_eval_rerun_records_each_episode_into_its_directory(tmp_path):
    from bt_manip.episodes.recording import RRD_FILE, rrd_entities

    out = tmp_path / "eval"
    argv = ["eval", "--levels", "1", "--episodes", "1", "--workers", "1", "--duration", "0.2"]
    assert main([*argv, "--out", str(out), "--rerun", "--quiet"]) == 0
    (episode,) = (out / "level1").iterdir()
    assert (episode / "telemetry.npz").exists()
    spans = rrd_entities(episode / RRD_FILE)
    assert spans["/world/cuboid"][1] == pytest.approx(0.2)
