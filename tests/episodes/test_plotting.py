"""Pictures: the run error plot, the evaluation score plot, and the episode GIF recorder."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from bt_manip.cli.main import main
from bt_manip.episodes import plotting
from bt_manip.episodes.evaluation import SUMMARY_FILE, Summary
from bt_manip.episodes.run_dir import (
    ERRORS_PLOT_FILE,
    RESULT_FILE,
    SCORES_PLOT_FILE,
    TRAJECTORY_FILE,
)

STEPS = 6000  # 6 s at 1 kHz


def _write_run(directory, tree="/nonexistent/tree.yaml"):
    """A synthetic episode directory: the cuboid is carried to the goal between 2 s and 5 s."""
    directory.mkdir(parents=True, exist_ok=True)
    t = np.arange(1, STEPS + 1) * 1e-3
    goal = {"position": [0.05, 0.0, 0.06], "orientation": [0.0, 0.0, 0.0, 1.0]}
    start = np.array([-0.05, 0.0, 0.01])
    fraction = np.clip((t - 2.0) / 3.0, 0.0, 1.0)[:, None]
    position = start + fraction * (np.array(goal["position"]) - start)
    yaw = np.radians(90.0) * (1.0 - fraction[:, 0])
    orientation = Rotation.from_euler("z", yaw[:, None]).as_quat()
    np.savez_compressed(
        directory / TRAJECTORY_FILE,
        object_position=position,
        object_orientation=orientation,
        torque=np.zeros((STEPS, 9)),
    )
    timeline = [
        {"path": "level4", "start_s": 0.0, "end_s": None, "status": "RUNNING"},
        {"path": "level4/Grasp", "start_s": 0.0, "end_s": 2.0, "status": "SUCCESS"},
        {"path": "level4/Reposition", "start_s": 2.0, "end_s": None, "status": "RUNNING"},
    ]
    result = {
        "difficulty": 4,
        "seed": 7,
        "tree": tree,
        "duration_s": STEPS / 1000,
        "goal": goal,
        "score": -321.0,
        "steps": STEPS,
        "tree_status": "RUNNING",
        "timeline": timeline,
    }
    (directory / RESULT_FILE).write_text(json.dumps(result))
    return directory


def _assert_readable_png(path, min_size=(600, 400)):
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.size[0] >= min_size[0] and image.size[1] >= min_size[1]
        pixels = np.asarray(image.convert("L"), dtype=float)
    assert pixels.std() > 10  # not a blank canvas
    assert path.stat().st_size > 20_000


def test_error_series_measures_the_trajectory(tmp_path):
    result, trajectory = plotting.load_run(_write_run(tmp_path / "run"))
    series = plotting.error_series(result, trajectory)
    assert series["t"][0] == pytest.approx(0.001) and len(series["t"]) == STEPS
    assert series["xy_mm"][0] == pytest.approx(100.0)
    assert series["z_mm"][0] == pytest.approx(-50.0)
    assert series["axis_deg"][0] == pytest.approx(90.0, abs=0.05)
    assert series["xy_mm"][-1] == pytest.approx(0.0, abs=1e-9)
    assert series["axis_deg"][-1] == pytest.approx(0.0, abs=1e-4)


def test_phases_are_the_action_primitives(tmp_path):
    result, _ = plotting.load_run(_write_run(tmp_path / "run"))
    phases = plotting.primitive_phases(result, end_s=6.0)  # tree missing: leaves of the timeline
    assert [(p.label, p.start_s, p.end_s) for p in phases] == [
        ("Grasp", 0.0, 2.0),
        ("Reposition", 2.0, 6.0),
    ]
    # With the stock tree the registry tells actions from conditions.
    result["tree"] = "level2"
    result["timeline"] = [
        {"path": "level2/grasp_and_carry/grasp and carry/Grasp", "start_s": 0.0, "end_s": 1.0,
         "status": "SUCCESS"},
        {"path": "level2/grasp_and_carry/grasp and carry/carry while grasped/ObjectGrasped",
         "start_s": 1.0, "end_s": 1.0, "status": "SUCCESS"},
    ]  # fmt: skip
    assert [p.label for p in plotting.primitive_phases(result, end_s=2.0)] == ["Grasp"]


def test_plot_run_writes_a_readable_png(tmp_path):
    run = _write_run(tmp_path / "run")
    path = plotting.plot_run(run)
    assert path == run / ERRORS_PLOT_FILE
    _assert_readable_png(path)
    assert plotting.plot_run(run, tmp_path / "elsewhere" / "e.png").is_file()


def test_plot_eval_writes_a_readable_png(tmp_path):
    rng = np.random.default_rng(0)
    records = [
        {"level": level, "index": i, "seed": i, "score": float(s), "success": s > -900}
        for level in (1, 2, 4)
        for i, s in enumerate(rng.normal(-500.0 * level, 200.0, size=12))
    ]
    summary = Summary.build([1, 2, 4], records, config={"seed": 3, "duration_s": 120.0})
    (tmp_path / SUMMARY_FILE).write_text(json.dumps(summary.to_dict()))
    path = plotting.plot_eval(tmp_path)
    assert path == tmp_path / SCORES_PLOT_FILE
    _assert_readable_png(path, min_size=(500, 400))


def test_plot_command_picks_the_kind_of_directory(tmp_path, capsys):
    run = _write_run(tmp_path / "run")
    assert main(["plot", str(run), "--out", str(tmp_path / "a.png")]) == 0
    assert (tmp_path / "a.png").is_file()
    (run / RESULT_FILE).write_text("{not json")
    assert main(["plot", str(run)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid JSON" in err[0]


def test_plot_eval_without_episodes_is_a_clear_error(tmp_path):
    (tmp_path / SUMMARY_FILE).write_text(json.dumps(Summary.build([1], []).to_dict()))
    with pytest.raises(ValueError, match="no finished episodes"):
        plotting.plot_eval(tmp_path)


# --------------------------------------------------------------------------- video


def test_video_recorder_writes_an_animated_gif(tmp_path):
    from bt_manip.episodes.video import VideoRecorder
    from bt_manip.sim.platform import CuboidPlatform
    from bt_manip.task.goals import Pose

    goal = Pose(position=np.array([0.05, 0.0, 0.05]), orientation=np.array([0, 0, 0, 1.0]))
    path = tmp_path / "clip" / "episode.gif"
    with CuboidPlatform(seed=0) as platform:
        recorder = VideoRecorder(platform, path, fps=10, width=160, height=120, goal_pose=goal)
        action = platform.Action(torque=np.zeros(9))  # the fingers sag under gravity
        captured = 0
        for step in range(400):
            platform.append_desired_action(action)
            captured += recorder.maybe_capture(step)
        assert recorder.close() == path
    assert captured == 4  # t = 0, 0.1, 0.2, 0.3 s
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.size == (160, 120)
        assert gif.n_frames == 4
        assert gif.info["duration"] == 100
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"), dtype=float)
        gif.seek(3)
        last = np.asarray(gif.convert("RGB"), dtype=float)
    assert first.std() > 10 and np.abs(first - last).mean() > 0.5  # a scene, and it moved
    with pytest.raises(RuntimeError, match="closed"):
        recorder.maybe_capture(500)


def test_video_recorder_rejects_bad_arguments(tmp_path):
    from bt_manip.episodes.video import VideoRecorder

    with pytest.raises(ValueError, match="fps"):
        VideoRecorder(object(), tmp_path / "x.gif", fps=0)
    with pytest.raises(TypeError, match="pybullet_client_id"):
        VideoRecorder(object(), tmp_path / "x.gif")
