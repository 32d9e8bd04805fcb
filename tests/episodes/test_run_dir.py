"""bt_manip.episodes.run_dir: the names of the run and evaluation files, and their readers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bt_manip.episodes import run_dir
from bt_manip.episodes.tasks import EpisodeTask


def test_names_of_an_episode_inside_an_evaluation(tmp_path):
    task = EpisodeTask(level=3, index=7, seed=42, duration_s=1.0)
    assert task.directory(tmp_path) == tmp_path / "level3" / "episode007-seed42"
    assert task.relative_dir == "level3/episode007-seed42"
    assert run_dir.episode_dir(tmp_path, 3, 7, 42) == task.directory(tmp_path)
    prefix = run_dir.staging_prefix(task.dir_name)
    assert run_dir.is_staging(prefix + "abc") and not run_dir.is_staging(task.dir_name)


def test_kind_of_directory(tmp_path):
    assert not run_dir.is_run_dir(tmp_path) and not run_dir.is_eval_dir(tmp_path)
    (tmp_path / run_dir.RESULT_FILE).write_text("{}")
    (tmp_path / run_dir.SUMMARY_FILE).write_text("{}")
    assert run_dir.is_run_dir(tmp_path) and run_dir.is_eval_dir(tmp_path)


def test_atomic_json_write_leaves_no_temporary_file(tmp_path):
    path = tmp_path / run_dir.SUMMARY_FILE
    run_dir.write_json_atomic(path, {"levels": {}, "x": [1, 2]})
    run_dir.write_json_atomic(path, {"levels": {"1": {}}})
    assert run_dir.read_json_object(path) == {"levels": {"1": {}}}
    assert path.read_text(encoding="utf-8") == run_dir.json_text({"levels": {"1": {}}})
    assert [p.name for p in tmp_path.iterdir()] == [run_dir.SUMMARY_FILE]


@pytest.mark.parametrize(
    ("text", "message"),
    [(None, "cannot read"), ("{oops", "invalid JSON at line 1"), ("[1]", "expected a JSON object")],
)
def test_json_reader_errors_name_the_file(tmp_path, text, message):
    path = tmp_path / run_dir.RESULT_FILE
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match=message) as error:
        run_dir.read_result(tmp_path)
    assert str(error.value).startswith(str(path))


def test_load_run_checks_goal_and_arrays(tmp_path):
    goal = {"position": [0.0, 0.0, 0.05], "orientation": [0.0, 0.0, 0.0, 1.0]}
    (tmp_path / run_dir.RESULT_FILE).write_text(json.dumps({"score": -1.0}))
    with pytest.raises(ValueError, match="no 'goal'"):
        run_dir.load_run(tmp_path)
    (tmp_path / run_dir.RESULT_FILE).write_text(json.dumps({"goal": goal}))
    with pytest.raises(ValueError, match="cannot read"):
        run_dir.load_run(tmp_path)
    trajectory = tmp_path / run_dir.TRAJECTORY_FILE
    np.savez(trajectory, object_position=np.zeros((5, 3)), object_orientation=np.zeros((5, 3)))
    with pytest.raises(ValueError, match="malformed 'object_orientation'"):
        run_dir.load_run(tmp_path)
    np.savez(trajectory, object_position=np.zeros((5, 3)), object_orientation=np.ones((5, 4)))
    result, arrays = run_dir.load_run(tmp_path)
    assert result["goal"] == goal and arrays["object_orientation"].shape == (5, 4)
