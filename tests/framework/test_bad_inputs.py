"""Bad input never crashes: the corpus under tests/bad_inputs/, broken plugins, NaN observations.

Every bad file given to ``bt-manip run`` must give a non-zero exit, one clear line on stderr per
problem naming the file (and line / node path where there is one), no traceback, and no output
directory. Plugins that fail on import or raise while running, and non-finite observations or
torques, must end the episode with one line and never send a non-finite or out-of-limit torque.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bt_manip.cli.main import main
from bt_manip.control.command import HoldPosition
from bt_manip.framework.build import build
from bt_manip.framework.registry import default_registry
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.spec import P, sequence, tree
from bt_manip.testing.fakes import FakePlatform, FakePose, make_fake_context

CORPUS = Path(__file__).resolve().parents[1] / "bad_inputs"
PLUGINS = CORPUS / "plugins"

#: Tree files with more than one problem: how many lines (one per problem) they give.
TREE_PROBLEMS = {"unknown_names.yaml": 2, "wrong_type_values.yaml": 2}

#: What each message must say (beyond the file name), lower case.
EXPECTED = {
    "trees/garbage_bytes.yaml": "not a utf-8 text",
    "trees/empty.yaml": "must be a mapping",
    "trees/plain_string.yaml": "must be a mapping",
    "trees/trees_not_mapping.yaml": "'trees' must be a mapping",
    "trees/unknown_builtin.yaml": "did you mean 'sequence'",
    "trees/unknown_names.yaml": "did you mean 'reposition'",
    "trees/wrong_format_version.yaml": "unsupported format 7",
    "trees/wrong_type_values.yaml": "must be a number",
    "trees/yaml_syntax.yaml": "yaml syntax error",
    "goals/outside_arena.json": "outside of the arena",
    "goals/below_table.json": "too low",
    "goals/zero_quaternion.json": "zero quaternion",
    "goals/wrong_length_quaternion.json": "list of 4 numbers",
    "goals/nan_position.json": "nan",
    "goals/unknown_difficulty.json": "'difficulty' must be one of",
    "goals/difficulty_string.json": "'difficulty' must be one of",
    "goals/truncated.json": "invalid json",
    "goals/empty.json": "invalid json",
    "goals/missing_goal.json": "missing field 'goal'",
    "goals/position_not_numbers.json": "only numbers",
    "goals/not_an_object.json": "expected a json object",
    "goals/garbage_bytes.json": "not a utf-8 text",
    "inits/outside_arena.json": "outside the arena",
    "inits/below_table.json": "below the table",
    "inits/standing_into_table.json": "below the table",
    "inits/zero_quaternion.json": "zero quaternion",
    "inits/wrong_length_quaternion.json": "list of 4 numbers",
    "inits/infinite_position.json": "nan or infinity",
    "inits/nan_orientation.json": "nan or infinity",
    "inits/truncated.json": "invalid json",
    "inits/empty.json": "invalid json",
    "inits/missing_position.json": "missing field 'position'",
    "inits/garbage_bytes.json": "not a utf-8 text",
}


def corpus(kind: str) -> list[Path]:
    return sorted((CORPUS / kind).iterdir())


def test_corpus_is_complete():
    listed = {f"{kind}/{p.name}" for kind in ("trees", "goals", "inits") for p in corpus(kind)}
    assert listed == set(EXPECTED)


def run_args(kind: str, path: Path, out: Path) -> list[str]:
    common = ["--duration", "0.05", "--out", str(out)]
    if kind == "trees":
        return ["run", "--level", "1", "--tree", str(path), *common]
    if kind == "goals":
        return ["run", "--goal", str(path), *common]
    return ["run", "--level", "1", "--init", str(path), *common]


@pytest.mark.parametrize("kind", ["trees", "goals", "inits"])
def test_each_bad_file_gives_one_line_per_problem(kind, tmp_path, capsys):
    for path in corpus(kind):
        out = tmp_path / path.stem
        code = main(run_args(kind, path, out))
        captured = capsys.readouterr()
        lines = captured.err.splitlines()
        where = f"{kind}/{path.name}"
        assert code == 1, where
        assert len(lines) == TREE_PROBLEMS.get(path.name, 1), (where, lines)
        for line in lines:
            assert line.startswith(f"bt-manip: error: {path}"), (where, line)
        assert EXPECTED[where] in captured.err.lower(), (where, captured.err)
        assert "Traceback" not in captured.err + captured.out
        assert not out.exists(), f"{where}: output directory created for bad input"


def test_validate_names_the_place_of_every_problem(capsys):
    paths = corpus("trees")
    assert main(["validate", *map(str, paths)]) == 1
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    for path in paths:
        mine = [line for line in lines if line.startswith(str(path))]
        assert len(mine) == TREE_PROBLEMS.get(path.name, 1), (path.name, mine)
    # several problems in one file: each names its own line and node path
    two = [line for line in lines if line.startswith(str(CORPUS / "trees/unknown_names.yaml"))]
    assert ":8 [t/Grasp]" in two[0] and ":9 [t/Repositon]" in two[1]
    assert f"0 of {len(paths)} valid" in captured.err


def test_bad_fault_options_are_one_line(tmp_path, capsys):
    cases = {
        ("--pose-noise", "2"): "--pose-noise must be MM,DEG",
        ("--pose-noise", "-1,2"): "--pose-noise must be >= 0",
        ("--drop-at", "soon"): "--drop-at must be SECONDS or LOW,HIGH",
        ("--drop-at", "0.5"): "must be before the end of the episode",
        ("--friction-range", "0.7,0.3"): "--friction-range must satisfy 0 < LO <= HI",
        ("--mass-range", "16,20"): "--mass-range (kg) must satisfy",
        ("--mass-range", "nan,1"): "--mass-range must be LO,HI",
    }
    for (flag, value), expected in cases.items():
        out = tmp_path / "out"
        args = ["run", "--level", "1", "--duration", "0.1", "--out", str(out), f"{flag}={value}"]
        code = main(args)
        err = capsys.readouterr().err.splitlines()
        assert code == 1 and len(err) == 1 and expected in err[0], (flag, value, err)
        assert not out.exists()


# --------------------------------------------------------------------------- plugins


@pytest.fixture
def bad_plugins(monkeypatch):
    """Make the deliberately broken plugin distribution visible to the default registry."""
    monkeypatch.syspath_prepend(str(PLUGINS))
    default_registry.cache_clear()
    yield
    default_registry.cache_clear()
    for name in [m for m in sys.modules if m.startswith("bt_manip_bad_plugins")]:
        del sys.modules[name]


def test_plugin_that_raises_on_import(bad_plugins, tmp_path, capsys):
    assert main(["primitives"]) == 1
    captured = capsys.readouterr()
    row = [line for line in captured.out.splitlines() if line.startswith("RaisesOnImport")]
    assert len(row) == 1 and "BROKEN" in row[0] and "bt-manip-bad-plugins 0.1" in row[0]
    [err] = captured.err.splitlines()
    assert "'bt-manip-bad-plugins 0.1'" in err and "simulated import failure" in err
    assert "RuntimeError" in err
    # a tree that uses it fails before any simulation, with one line naming file, line and node
    uses = CORPUS / "plugin_trees" / "uses_broken_import.yaml"
    out = tmp_path / "out"
    assert main(["run", "--level", "1", "--tree", str(uses), "--out", str(out)]) == 1
    [err] = capsys.readouterr().err.splitlines()
    assert err.startswith(f"bt-manip: error: {uses}:8 [broken/RaisesOnImport]: plugin")
    assert "failed to load: RuntimeError: simulated import failure" in err
    assert not out.exists()


def test_primitive_that_raises_in_update_halts_with_one_line(bad_plugins, tmp_path, capsys):
    import json

    from bt_manip.episodes.run_dir import RESULT_FILE, TRAJECTORY_FILE

    uses = CORPUS / "plugin_trees" / "uses_raising.yaml"
    out = tmp_path / "out"
    args = ["run", "--level", "1", "--tree", str(uses), "--duration", "0.05", "--out", str(out)]
    assert main(args) == 1
    captured = capsys.readouterr()
    [err] = captured.err.splitlines()
    assert err.startswith("bt-manip: error: [raising/RaisesInUpdate] on_running() raised")
    assert "ZeroDivisionError" in err and "t=0.008 s" in err  # third tick at 250 Hz
    result = json.loads((out / RESULT_FILE).read_text())
    assert result["tree_status"] == "HALTED" and result["steps"] == 8
    assert result["error"]["node_path"] == "raising/RaisesInUpdate"
    torque = np.load(out / TRAJECTORY_FILE)["torque"]
    assert np.isfinite(torque).all() and np.abs(torque).max() <= 0.397


def test_cli_subprocess_prints_one_line_and_traceback_only_with_debug(tmp_path):
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(PLUGINS), os.environ.get("PYTHONPATH", "")])
    )
    goal = CORPUS / "goals" / "nan_position.json"
    command = [sys.executable, "-m", "bt_manip.cli.main"]
    proc = subprocess.run(
        [*command, "run", "--goal", str(goal), "--out", str(tmp_path / "a")],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    # one line: the simulator's import banners (pybullet, gym) are swallowed by the CLI
    assert proc.returncode == 1 and proc.stderr.splitlines() == [
        f"bt-manip: error: {goal}: field 'goal.position' contains NaN or infinity: [nan, 0.0, 0.01]"
    ]
    proc = subprocess.run(
        [*command, "--debug", "run", "--goal", str(goal), "--out", str(tmp_path / "b")],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert proc.returncode == 1 and "Traceback" in proc.stderr and "TaskFileError" in proc.stderr


# --------------------------------------------------------------------------- NaN and limits


class NaNAfter(FakePlatform):
    """A fake platform whose joint velocity (or camera pose) turns NaN from a given step on."""

    def __init__(self, bad_robot_from: int | None = None, bad_camera: bool = False) -> None:
        super().__init__()
        self.bad_robot_from = bad_robot_from
        self.bad_camera = bad_camera

    def get_robot_observation(self, t):
        observation = super().get_robot_observation(t)
        if self.bad_robot_from is not None and t >= self.bad_robot_from:
            observation.velocity[4] = np.nan
        return observation

    def get_camera_observation(self, t):
        observation = super().get_camera_observation(t)
        if self.bad_camera and 8 <= t < 40:
            pose = FakePose(np.array([np.nan, 0.0, 0.01]), np.array([0.0, 0.0, 0.0, 1.0]), t)
            return SimpleNamespace(object_pose=pose, filtered_object_pose=pose, timestamp=t * 1e-3)
        return observation


def run_fake(registry, platform, spec=None, duration_s=0.1):
    context = make_fake_context(platform)
    built = build(spec or tree("t", P.PushFor(duration_s=1.0)), registry, context)
    runner = Runner(
        built, goal_pose=FakePose(), level=1, config=RunnerConfig(duration_s=duration_s)
    )
    return runner, runner.run(), context


def test_nan_robot_observation_stops_without_sending_another_torque(registry):
    platform = NaNAfter(bad_robot_from=21)
    runner, result, context = run_fake(registry, platform)
    assert result.error is not None and result.error.node_path == "<platform>"
    assert "non-finite joint velocity (joints [4])" in result.error.message
    assert "at step 21 (t=0.021 s)" in result.error.message
    assert result.steps == 21 and len(platform.torques) == 21  # nothing after the NaN
    assert all(np.isfinite(tau).all() and np.abs(tau).max() <= 0.397 for tau in platform.torques)
    assert result.tree_status == "HALTED"
    assert ("error", "<platform>") in [(e.kind, e.path) for e in runner.events.events]
    # NaN before the first step: not a single torque
    platform = NaNAfter(bad_robot_from=0)
    _, result, _ = run_fake(registry, platform)
    assert result.steps == 0 and platform.torques == [] and "step 0" in result.error.message


def test_nan_camera_pose_is_skipped_with_a_warning(registry):
    platform = NaNAfter(bad_camera=True)
    runner, result, context = run_fake(registry, platform, spec=tree("t", P.HoldStill()))
    assert result.error is None and result.steps == 100
    warnings = [e for e in runner.events.events if e.kind == "warning"]
    assert warnings and all(e.path == "<camera>" for e in warnings)
    assert warnings[0].reason == "non_finite_camera_pose"
    assert all(np.isfinite(tau).all() for tau in platform.torques)


def test_non_finite_torque_is_never_sent_and_names_the_commanding_node(registry):
    platform = FakePlatform()
    context = make_fake_context(platform)
    spec = tree("t", sequence(P.PushFor(duration_s=1.0), P.HoldStill(), memory=True))
    built = build(spec, registry, context)
    calls = []

    def torques(q, dq, setpoint):
        calls.append(1)
        return np.full(9, np.nan) if len(calls) > 5 else np.full(9, 2.0)

    context.controller.torques = torques
    runner = Runner(built, goal_pose=FakePose(), level=1, config=RunnerConfig(duration_s=0.1))
    result = runner.run()
    assert len(platform.torques) == 5 and all(np.all(t == 0.397) for t in platform.torques)
    assert result.error.node_path == "t/PushFor" and result.error.hook == "controller"
    assert "non-finite torques" in result.error.message
    assert isinstance(context.command, HoldPosition)  # halted into the safe hold


def test_step_hook_that_raises_ends_the_episode_like_a_node(registry):
    context = make_fake_context()
    built = build(tree("t", P.HoldStill()), registry, context)

    def exploding_hook(step, t):
        if step == 7:
            raise OSError("disk full")

    runner = Runner(
        built,
        goal_pose=FakePose(),
        level=1,
        config=RunnerConfig(duration_s=0.1),
        step_hooks=[exploding_hook],
    )
    result = runner.run()
    assert result.steps == 7 and result.error.node_path == "<step hook exploding_hook>"
    assert "disk full" in result.error.message
