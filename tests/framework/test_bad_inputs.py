"""Bad input never crashes: the corpus under tests/bad_inputs/, broken plugins, NaN observations.

Every bad file given to ``bt-manip run`` must give a non-zero exit, one clear line on stderr per
problem naming the file (and line / node path where there is one), no traceback, and no output
directory. Hostile files (alias and subtree bombs, deep nesting, huge files; the big ones are
written at test time) must be refused the same way, with a short line, in little memory, also
under a 1.5 GB address-space limit. Plugins that fail on import or raise while running, and
non-finite observations or torques, must end the episode with one line and never send a
non-finite or out-of-limit torque.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bt_manip.cli.main import main
from bt_manip.control.command import HoldPosition
from bt_manip.episodes.episode import read_goal, read_initial_pose
from bt_manip.framework.build import build
from bt_manip.framework.registry import default_registry
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.spec import P, sequence, tree
from bt_manip.framework.validation import validate_file
from bt_manip.testing.fakes import FakePlatform, FakePose, make_fake_context

CORPUS = Path(__file__).resolve().parents[1] / "bad_inputs"
STOCK_TREES = Path(__file__).resolve().parents[2] / "trees"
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
    "trees/alias_bomb.yaml": "anchor &x0 is not allowed",
    "trees/python_object_tag.yaml": "could not determine a constructor for the tag",
    "trees/subtree_bomb.yaml": "more than 20000 nodes with subtrees inserted",
    "trees/subtree_chain.yaml": "nested deeper than 50 levels with subtrees inserted",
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
        ("--camera-outliers", "150"): "--camera-outliers must be RATE_PCT[,MAX_MM,MAX_DEG]",
        ("--camera-outliers", "3,30"): "--camera-outliers must be RATE_PCT[,MAX_MM,MAX_DEG]",
        ("--camera-dropouts", "0.5,0"): "--camera-dropouts must be MAX_GAP_S[,PERIOD_S]",
        ("--camera-flips", "x"): "--camera-flips must be RATE_PCT",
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


# --------------------------------------------------------------------------- hostile files


def _tree_with_value(value: str) -> str:
    return f"format: 1\ntrees:\n  t:\n    Grasp: {{normal_force_n: {value}}}\n"


def _block_nesting(depth: int) -> str:
    """A tree file whose parameter is a block mapping nested ``depth`` deep."""
    lines = ["format: 1", "trees:", "  t:", "    Grasp:", "      normal_force_n:"]
    lines += [" " * (8 + 2 * level) + "k:" for level in range(depth)]
    return "\n".join(lines) + " 1\n"


def _goal_with(goal: str) -> str:
    return f'{{"difficulty": 1, "goal": {goal}}}'


#: Hostile files written at test time: name -> (kind, contents, what the one line must say).
#: Alias and subtree bombs are small and live in the corpus (tests/bad_inputs/trees/).
HOSTILE: dict[str, tuple[str, Callable[[], str], str]] = {
    "deep_flow.yaml": (
        "trees",
        lambda: _tree_with_value("[" * 5000 + "]" * 5000),
        "nested deeper than 100 levels",
    ),
    "deep_block.yaml": ("trees", lambda: _block_nesting(300), "nested deeper than 100 levels"),
    "huge.yaml": ("trees", lambda: "format: 1\n# " + "x" * (2 << 20), "larger than 1024 kib"),
    "many_values.yaml": (
        "trees",
        lambda: _tree_with_value("[" + "1, " * 300_000 + "1]"),  # 900 KB, under the size limit
        "more than 10000 yaml values",
    ),
    "huge_integer.yaml": ("trees", lambda: _tree_with_value("1" * 5000), "cannot read the value"),
    "long_type.yaml": (
        "trees",
        lambda: "format: 1\ntrees:\n  t:\n    - " + "X" * 100_000 + "\n",
        "a node must be a name or a one-key mapping",
    ),
    "long_name.yaml": (
        "trees",
        lambda: "format: 1\ntrees:\n  t: " + "X" * 100_000 + "\n",
        "unknown node type 'xxxxxxxx",
    ),
    "long_value.yaml": (
        "trees",
        lambda: _tree_with_value('"' + "x" * 100_000 + '"'),
        "must be a number, got str 'xxxx",
    ),
    "deep_100000.json": ("goals", lambda: "[" * 100_000 + "]" * 100_000, "larger than 64 kib"),
    "deep_10000.json": (
        "goals",
        lambda: _goal_with("[" * 10_000 + "]" * 10_000),
        "json nested deeper than 16 levels at line 1 column 42",
    ),
    "brackets_in_strings.json": (
        "goals",  # brackets inside strings are not nesting: the file is read, then refused
        lambda: _goal_with('{"position": "' + "[" * 1000 + '", "orientation": [0, 0, 0, 1]}'),
        "field 'goal.position' must be a list of 3 numbers",
    ),
    "huge.json": ("goals", lambda: " " * (1 << 20) + "{}", "larger than 64 kib"),
    "huge_integer.json": ("goals", lambda: _goal_with("1" * 5000), "exceeds the limit"),
    "long_difficulty.json": (
        "goals",
        lambda: '{"difficulty": "' + "x" * 60_000 + '"}',
        "'difficulty' must be one of [1, 2, 3, 4], got 'xxx",
    ),
    "deep_init.json": (
        "inits",
        lambda: '{"position": ' + "[" * 10_000 + "]" * 10_000 + "}",
        "json nested deeper than 16 levels",
    ),
}

SHORT_LINE_CHARS = 800
"""How long a line about a hostile file may be beyond ``bt-manip: error: <file>`` [characters]
(its message and node path are cut; the files are 5 KB to 2 MB)."""

MEMORY_CAP_BYTES = int(1.5 * 2**30)
"""The address-space limit (RLIMIT_AS) the CLI must refuse hostile files under [bytes]."""


def write_hostile(name: str, directory: Path) -> Path:
    path = directory / name
    path.write_text(HOSTILE[name][1](), encoding="utf-8")
    return path


def assert_short_line(line: str, path: Path, expected: str, prefix: str = "") -> None:
    assert line.startswith(f"{prefix}{path}"), line[:300]
    assert expected in line.lower(), line[:1000]
    assert len(line) - len(f"{prefix}{path}") <= SHORT_LINE_CHARS, line[:300]


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_file_is_refused_with_one_short_line(name, tmp_path, capsys):
    kind, _, expected = HOSTILE[name]
    path = write_hostile(name, tmp_path)
    out = tmp_path / "out"
    assert main(run_args(kind, path, out)) == 1
    captured = capsys.readouterr()
    [line] = captured.err.splitlines()
    assert_short_line(line, path, expected, prefix="bt-manip: error: ")
    assert "Traceback" not in captured.err + captured.out
    assert not out.exists()
    if kind == "trees":
        assert main(["validate", str(path)]) == 1
        captured = capsys.readouterr()
        [line] = captured.out.splitlines()
        assert_short_line(line, path, expected)


def peak_allocation(read: Callable[[], object]) -> int:
    """Peak bytes Python allocates while ``read()`` runs (its exception is swallowed)."""
    tracemalloc.start()
    try:
        read()
    except Exception:  # noqa: BLE001 - the refusal itself is checked elsewhere
        pass
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


def test_hostile_files_are_refused_in_little_memory(registry, tmp_path):
    """The work is bounded: each refusal allocates a few times the file at most, never the
    expansion (the alias bomb once took 4.4 GB)."""
    # (tracemalloc slows the pure-Python YAML scanner several times over, so the long-string
    # and 5000-deep files, whose memory the 1.5 GB test below covers, are left out here)
    names = [name for name in sorted(HOSTILE) if not name.startswith(("long_", "deep_flow"))]
    paths = [write_hostile(name, tmp_path) for name in names]
    paths += [CORPUS / "trees" / name for name in ("alias_bomb.yaml", "subtree_bomb.yaml")]
    paths.append(CORPUS / "trees" / "subtree_chain.yaml")
    # imports happen on first use, outside the measurement
    goal = tmp_path / "goal.json"
    goal.write_text(_goal_with('{"position": [0, 0, 0.05], "orientation": [0, 0, 0, 1]}'))
    read_goal(goal)
    validate_file(STOCK_TREES / "level1.yaml", registry)
    for path in paths:
        if path.suffix == ".yaml":
            peak = peak_allocation(lambda path=path: validate_file(path, registry))
        else:
            reader = read_initial_pose if path.name == "deep_init.json" else read_goal
            peak = peak_allocation(lambda path=path, reader=reader: reader(path))
        assert peak < 8 * min(path.stat().st_size, 2**20) + 16 * 2**20, (path.name, peak)


def _limit_address_space() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))


def test_hostile_files_are_refused_under_a_memory_cap(tmp_path):
    """The CLI in a subprocess limited to 1.5 GB of address space: one line per file, no
    traceback (before the limits, the alias bomb and deep files ended in a MemoryError or
    RecursionError traceback). The timeout is only a safety net."""
    command = [sys.executable, "-m", "bt_manip.cli.main"]
    trees = [
        CORPUS / "trees" / "alias_bomb.yaml",
        CORPUS / "trees" / "subtree_bomb.yaml",
        write_hostile("deep_flow.yaml", tmp_path),
    ]
    proc = subprocess.run(
        [*command, "validate", *map(str, trees)],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_limit_address_space,
    )
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr[-2000:]
    assert proc.stderr.splitlines() == ["0 of 3 valid"]
    lines = proc.stdout.splitlines()
    assert len(lines) == 3, lines
    expected = ["anchor &x0 is not allowed", "more than 20000 nodes", "nested deeper than 100"]
    for line, path, what in zip(lines, trees, expected, strict=True):
        assert_short_line(line, path, what)
    for name in ("deep_100000.json", "deep_10000.json"):
        goal = write_hostile(name, tmp_path)
        proc = subprocess.run(
            [*command, "run", "--goal", str(goal), "--out", str(tmp_path / "out")],
            capture_output=True,
            text=True,
            timeout=300,
            preexec_fn=_limit_address_space,
        )
        assert proc.returncode == 1, proc.stderr[-2000:]
        [line] = proc.stderr.splitlines()
        assert_short_line(line, goal, HOSTILE[name][2], prefix="bt-manip: error: ")
        assert not (tmp_path / "out").exists()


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
