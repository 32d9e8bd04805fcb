"""bt_manip.episodes.evaluation: seeds, worker/backend independence, resume after interrupt,
statistics.

The simulation tests run real (short) episodes through the process pool; together they take about
a minute on 2 busy cores.
"""

from __future__ import annotations

import io
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bt_manip.cli import evaluation as cli_eval
from bt_manip.cli.main import main
from bt_manip.episodes.evaluation import (
    SUMMARY_FILE,
    EpisodeOutput,
    EpisodeTask,
    LevelSummary,
    Summary,
    episode_seed,
    evaluate,
    final_errors,
    is_success,
    make_tasks,
    read_finished,
    write_episode,
)
from bt_manip.episodes.run_dir import RESULT_FILE, RUN_FILES, TRAJECTORY_FILE

SHORT_S = 2.0  # long enough for the stock trees to start grasping


@pytest.fixture(scope="module")
def local_one_worker(tmp_path_factory):
    """Levels 2 and 4, one episode each, one worker (shared by the comparison tests)."""
    out = tmp_path_factory.mktemp("eval_w1")
    summary = evaluate(
        levels=(2, 4),
        episodes=1,
        seed=11,
        workers=1,
        duration_s=SHORT_S,
        out_dir=out,
        progress=False,
    )
    return out, summary


def _scores(summary: Summary) -> list[tuple[int, int, int, float]]:
    return [(r["level"], r["index"], r["seed"], r["score"]) for r in summary.records]


# --------------------------------------------------------------------------- seeds


def test_episode_seeds_depend_only_on_seed_level_index():
    assert episode_seed(3, 1, 0) == episode_seed(3, 1, 0)
    seeds = {episode_seed(3, level, i) for level in (1, 2, 3, 4) for i in range(50)}
    assert len(seeds) == 200  # all distinct
    assert episode_seed(3, 1, 0) != episode_seed(4, 1, 0)
    # Adding episodes or levels never changes the existing ones.
    small = make_tasks([2], 3, seed=5, duration_s=1.0)
    large = make_tasks([1, 2], 10, seed=5, duration_s=1.0)
    assert small == [t for t in large if t.level == 2][:3]
    with pytest.raises(ValueError, match="seed"):
        episode_seed(-1, 1, 0)


# --------------------------------------------------------------------------- determinism


def test_scores_do_not_depend_on_worker_count(local_one_worker, tmp_path):
    out1, one = local_one_worker
    two = evaluate(
        levels=(2, 4),
        episodes=1,
        seed=11,
        workers=2,
        duration_s=SHORT_S,
        out_dir=tmp_path,
        progress=False,
    )
    assert one.ran == two.ran == 2 and not one.failed and not two.failed
    assert _scores(one) == _scores(two)  # bit-identical floats
    # The episodes really ran (a node that raises ends one early), with `bt-manip run`'s files.
    for record in one.records:
        assert 0 < record["steps"] <= round(SHORT_S * 1000)
        directory = out1 / record["dir"]
        assert set(RUN_FILES) <= {p.name for p in directory.iterdir()}
        with np.load(directory / TRAJECTORY_FILE) as trajectory:
            assert trajectory["object_position"].shape == (record["steps"], 3)


def test_ray_backend_matches_local(local_one_worker, tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'bt-manip[ray]')")
    _, local = local_one_worker
    if ray.is_initialized():
        ray.shutdown()
    summary = evaluate(
        levels=(2, 4),
        episodes=1,
        seed=11,
        workers=2,
        backend="ray",
        duration_s=SHORT_S,
        out_dir=tmp_path,
        progress=False,
    )
    assert not ray.is_initialized()  # the local Ray it started is shut down again
    assert summary.ran == 2 and not summary.failed
    assert _scores(summary) == _scores(local)


# --------------------------------------------------------------------------- resume


class _StopError(Exception):
    pass


def test_interrupted_eval_resumes_without_losing_or_redoing(tmp_path):
    kwargs = dict(levels=(1,), episodes=3, seed=2, workers=1, duration_s=0.5, out_dir=tmp_path)
    seen = []

    def stop_after_first(record):
        seen.append(record)
        raise _StopError

    with pytest.raises(_StopError):
        evaluate(**kwargs, progress=False, on_result=stop_after_first)
    level_dir = tmp_path / "level1"
    finished = sorted(p for p in level_dir.iterdir() if not p.name.startswith("."))
    assert [p.name for p in finished] == [f"episode000-seed{seen[0]['seed']}"]
    partial = json.loads((tmp_path / SUMMARY_FILE).read_text())
    assert partial["ran"] == 1 and partial["levels"]["1"]["episodes"] == 1
    first_result = finished[0] / RESULT_FILE
    stamp = (first_result.stat().st_mtime_ns, first_result.stat().st_ino)

    progress = io.StringIO()
    summary = evaluate(**kwargs, progress=progress)
    assert (summary.skipped, summary.ran) == (1, 2)  # nothing redone, nothing lost
    assert (first_result.stat().st_mtime_ns, first_result.stat().st_ino) == stamp
    assert summary.levels[1].episodes == 3
    assert summary.levels[1].seeds == [episode_seed(2, 1, i) for i in range(3)]
    assert not [p for p in level_dir.iterdir() if p.name.startswith(".")]  # no leftovers
    assert "3/3 (1 already done)" in progress.getvalue()

    # A third run finds everything done and runs nothing.
    again = evaluate(**kwargs, progress=False)
    assert (again.skipped, again.ran) == (3, 0)
    assert again.levels[1].scores == summary.levels[1].scores


def test_resume_refuses_episodes_made_with_other_settings(tmp_path):
    task = EpisodeTask(level=1, index=0, seed=episode_seed(0, 1, 0), duration_s=5.0)
    write_episode(EpisodeOutput(task, {RESULT_FILE: b'{"score": -1.0}'}, {}), tmp_path)
    other = EpisodeTask(level=1, index=0, seed=task.seed, duration_s=9.0)
    with pytest.raises(ValueError, match="duration_s=5.0"):
        read_finished(other, tmp_path)
    assert read_finished(task, tmp_path)["score"] == -1.0


# --------------------------------------------------------------------------- statistics


def _record(level, index, score, success=False, node_error=None):
    return {
        "level": level,
        "index": index,
        "seed": 100 + index,
        "score": score,
        "success": success,
        "node_error": node_error,
        "full_length": node_error is None,
    }


def test_summary_statistics_and_weighted_total():
    records = [
        _record(1, 2, -300.0),
        _record(1, 0, -100.0, success=True),
        _record(1, 1, -250.0),
        _record(1, 3, -1000.0, success=True, node_error="boom"),
        _record(3, 0, -2000.0),
        _record(3, 1, -4000.0, success=True),
    ]
    summary = Summary.build([1, 3], records)
    one = summary.levels[1]
    assert one.episodes == 4
    assert one.scores == [-100.0, -250.0, -300.0, -1000.0]  # index order
    assert one.seeds == [100, 101, 102, 103]
    assert one.mean == pytest.approx(statistics.fmean(one.scores))
    assert one.median == pytest.approx(-275.0)
    assert (one.min, one.max) == (-1000.0, -100.0)
    assert one.success_rate == 0.5 and one.node_errors == 1 and one.short_episodes == 1
    assert summary.levels[3].median == pytest.approx(-3000.0)
    assert summary.weighted_total == pytest.approx(1 * -275.0 + 3 * -3000.0)
    data = json.loads(json.dumps(summary.to_dict()))
    assert data["levels"]["1"]["median"] == -275.0
    table = summary.table()
    assert "-275.0" in table and "-9275.0" in table and "50%" in table
    assert "1 episode(s) ended early" in table


def test_empty_level_is_nan_in_memory_and_null_in_json():
    summary = Summary.build([2], [])
    assert math.isnan(summary.levels[2].median) and math.isnan(summary.weighted_total)
    assert summary.to_dict()["levels"]["2"]["median"] is None
    assert LevelSummary.from_records(2, []).episodes == 0


def test_success_criterion_from_final_pose():
    identity = [0.0, 0.0, 0.0, 1.0]
    result = {
        "goal": {"position": [0.0, 0.0, 0.05], "orientation": identity},
        "final_pose": {"position": [0.006, 0.006, 0.059], "orientation": identity},
    }
    errors = final_errors(result)
    assert errors["xy_error_m"] == pytest.approx(math.hypot(0.006, 0.006))
    assert errors["z_error_m"] == pytest.approx(0.009)
    assert is_success(1, errors)
    # 20 deg about x tilts the long axis (object y) by 20 deg: fails at level 4 only.
    c, s = math.cos(math.radians(10)), math.sin(math.radians(10))
    result["final_pose"]["orientation"] = [s, 0.0, 0.0, c]
    errors = final_errors(result)
    assert errors["axis_error_deg"] == pytest.approx(20.0)
    assert is_success(3, errors) and not is_success(4, errors)
    # Rotation about the long axis itself is free.
    result["final_pose"]["orientation"] = [0.0, s, 0.0, c]
    assert is_success(4, final_errors(result))
    result["final_pose"]["position"] = [0.0, 0.0, 0.061]
    assert not is_success(1, final_errors(result))
    assert not is_success(1, None)


# --------------------------------------------------------------------------- arguments and CLI


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"levels": [5]}, "levels"),
        ({"levels": [1, 1]}, "levels"),
        ({"episodes": 0}, "episodes"),
        ({"workers": 0}, "workers"),
        ({"backend": "slurm"}, "backend"),
        ({"duration_s": -1.0}, "duration_s"),
        ({"ray_address": "auto"}, "ray_address"),
    ],
)
def test_bad_arguments_name_the_parameter(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        evaluate(**{"out_dir": tmp_path, "progress": False, **kwargs})


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["eval", "--levels", "1,7", "--episodes", "1", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert err == "bt-manip: error: --levels must be among 1, 2, 3, 4, got 7"
    assert main(["plot", str(tmp_path)]) == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert cli_eval.parse_levels("4,2") == [4, 2]


def test_eval_passes_fault_injection_to_every_episode(tmp_path):
    """`bt-manip eval --pose-noise ...` runs each episode with those faults, and says so."""
    out = tmp_path / "noisy"
    code = main(
        [
            "eval",
            "--levels",
            "2",
            "--episodes",
            "1",
            "--seed",
            "3",
            "--workers",
            "1",
            "--duration",
            "0.3",
            "--pose-noise",
            "2,2",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    (result_file,) = out.glob(f"level2/*/{RESULT_FILE}")
    injected = json.loads(result_file.read_text())["faults"]
    assert injected["pose_noise_mm"] == pytest.approx(2.0)
    assert injected["pose_noise_deg"] == pytest.approx(2.0)
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert summary["config"]["faults"]["pose_noise_m"] == pytest.approx(0.002)
    # A rerun with other faults must not silently mix them into the same directory.
    with pytest.raises(ValueError, match="other settings"):
        from bt_manip.episodes.evaluation import evaluate
        from bt_manip.sim.faults import FaultConfig

        evaluate(
            levels=(2,),
            episodes=1,
            seed=3,
            workers=1,
            duration_s=0.3,
            out_dir=out,
            progress=False,
            faults=FaultConfig(pose_noise_m=0.001),
        )
    # ... nor the same noise with camera faults added.
    with pytest.raises(ValueError, match="camera_flip_rate"):
        evaluate(
            levels=(2,),
            episodes=1,
            seed=3,
            workers=1,
            duration_s=0.3,
            out_dir=out,
            progress=False,
            faults=FaultConfig(
                pose_noise_m=0.002, pose_noise_rad=math.radians(2), camera_flip_rate=0.02
            ),
        )


def _state_and_parent(pid: int) -> tuple[str, int] | None:
    """A process's state letter and parent pid from /proc (Linux), ``None`` once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return fields[0], int(fields[1])


def _alive(pid: int) -> bool:
    stat = _state_and_parent(pid)
    return stat is not None and stat[0] != "Z"


def _children(pid: int) -> list[int]:
    """Live processes whose parent is ``pid``."""
    children = []
    for entry in Path("/proc").iterdir():
        stat = _state_and_parent(int(entry.name)) if entry.name.isdigit() else None
        if stat is not None and stat[0] != "Z" and stat[1] == pid:
            children.append(int(entry.name))
    return children


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_stops_the_eval_and_its_workers(tmp_path):
    """`kill PID` of an evaluation must not leave its pool's workers running episodes for
    nobody: the command exits through its clean-up (143) and every worker ends with it."""
    command = [sys.executable, "-m", "bt_manip.cli.main", "eval", "--levels", "1",
               "--episodes", "2", "--workers", "2", "--duration", "60", "-q",
               "--out", str(tmp_path / "eval")]  # fmt: skip
    log = tmp_path / "eval.log"  # not a pipe: a surviving worker would hold it open
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=log.open("wb"))
    try:
        workers: list[int] = []
        for _ in range(600):  # the pool's workers (and its resource tracker) start
            workers = _children(process.pid)
            if len(workers) >= 3 or process.poll() is not None:
                break
            time.sleep(0.1)
        assert process.poll() is None and len(workers) >= 3, "the evaluation did not start"
        time.sleep(2.0)  # the workers are importing or running their episodes
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=120) == 128 + signal.SIGTERM, log.read_text()
        for _ in range(600):
            if not any(_alive(pid) for pid in workers):
                break
            time.sleep(0.1)
        assert not any(_alive(pid) for pid in workers)
    finally:
        for pid in [process.pid, *workers]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        process.wait()
    level_dir = tmp_path / "eval" / "level1"
    assert not level_dir.is_dir() or not list(level_dir.glob(".*"))  # no staging left behind
