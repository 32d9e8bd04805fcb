"""The bt-manip CLI: validate exit codes, listings, show formats, errors without tracebacks,
plugin choice, named plugin trees, the run() convenience."""

from __future__ import annotations

import importlib.metadata
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bt_manip.cli.main import main
from bt_manip.framework.registry import AUTOLOAD_ENV, default_registry
from bt_manip.framework.tree_catalogue import default_catalogue
from bt_manip.testing.fake_distributions import make_distribution

BAD_PLUGINS = Path(__file__).resolve().parents[1] / "bad_inputs" / "plugins"

BAD_TREE = """\
format: 1
trees:
  t:
    Sequence:
      memory: true
      children:
        - Grasp: {normal_force_n: 9.0}
        - Repositon
"""


def test_validate_exit_codes_and_every_error_printed(tmp_path, capsys):
    assert main(["validate", "level1", "level2", "level3", "level4"]) == 0
    assert "level4: ok" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_TREE)
    assert main(["validate", "level1", str(bad)]) == 1
    out = capsys.readouterr().out.splitlines()
    errors = [line for line in out if line.startswith(str(bad))]
    assert len(errors) == 2
    assert (
        f"{bad}:7 [t/Grasp]" in errors[0] and "normal_force_n' = 9.0 is out of range" in errors[0]
    )
    assert f"{bad}:8 [t/Repositon]" in errors[1] and "did you mean 'Reposition'?" in errors[1]
    assert main(["validate", str(tmp_path / "missing.yaml")]) == 1
    assert "no such tree file" in capsys.readouterr().out


def test_primitives_and_describe(capsys):
    assert main(["primitives"]) == 0
    out = capsys.readouterr().out
    for name in ("Grasp", "Rotate45", "Reposition", "ObjectGrasped", "YawAligned"):
        assert name in out
    from bt_manip import __version__

    assert f"bt-manip {__version__}" in out  # the installed distribution names the stock ones
    assert main(["describe", "Reposition"]) == 0
    out = capsys.readouterr().out
    manifest = default_registry().manifest("Reposition")
    speed = next(p for p in manifest.params if p.name == "speed_mps")
    low, high = speed.bounds
    assert f"speed_mps (float, default {speed.default}, m/s, in [{low}, {high}])" in out
    assert "failure reasons: " + ", ".join(manifest.failure_reasons) in out
    assert main(["describe", "Timeout"]) == 0
    assert "duration_s (float, required, s)" in capsys.readouterr().out
    assert main(["describe", "Grsp"]) == 1
    assert "did you mean 'Grasp'?" in capsys.readouterr().err


def test_show_formats(capsys):
    assert main(["show", "level1"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "-^- keep trying until the episode ends (Repeat, count=-1)" in out  # type and params
    assert any(line.strip() == "-^- grasp_and_carry (Subtree)" for line in out)
    assert out[-1].startswith("legend: {-} Sequence, memory: true   [-] Sequence, memory: false")
    assert main(["show", "level4", "--format", "dot"]) == 0
    assert capsys.readouterr().out.lstrip().startswith("digraph")
    code = main(["show", "level1", "--format", "svg"])
    if shutil.which("dot") is None:
        assert code == 1
        assert "needs Graphviz's 'dot'" in capsys.readouterr().err
    else:
        assert code == 0 and "<svg" in capsys.readouterr().out


def test_errors_are_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_TREE)
    proc = subprocess.run(
        [sys.executable, "-m", "bt_manip.cli.main", "show", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()  # one line per problem, each naming file, line and node
    assert len(lines) == 2
    assert lines[0].startswith(f"bt-manip: error: {bad}:7 [t/Grasp]")
    assert lines[1].startswith(f"bt-manip: error: {bad}:8 [t/Repositon]")


def test_run_refuses_to_overwrite_results(tmp_path, capsys):
    (tmp_path / "result.json").write_text("{}")
    assert main(["run", "--level", "1", "--out", str(tmp_path)]) == 1
    assert "already holds result.json" in capsys.readouterr().err
    assert main(["run", "--level", "7"]) == 1
    assert "--level must be 1, 2, 3 or 4" in capsys.readouterr().err


def test_usage_errors(capsys):
    with pytest.raises(SystemExit) as info:
        main(["validate"])  # argparse: a TREE is required
    assert info.value.code == 2
    assert main(["run"]) == 1
    assert "--level is required unless --goal" in capsys.readouterr().err
    for lead in ("0", "5", "two"):
        with pytest.raises(SystemExit) as info:
            main(["run", "--level", "1", "--realtime", "--action-lead", lead])
        assert info.value.code == 2
        assert f"--action-lead: expected an integer from 1 to 4, got '{lead}'" in (
            capsys.readouterr().err
        )


def test_run_records_a_video_through_a_step_hook(tmp_path, capsys):
    from PIL import Image

    gif = tmp_path / "video" / "episode.gif"
    args = ["run", "--level", "2", "--duration", "0.25", "--out", str(tmp_path / "run")]
    assert main([*args, "--video", str(gif), "--video-fps", "12"]) == 0
    assert f"wrote {gif}" in capsys.readouterr().out
    with Image.open(gif) as image:
        assert image.n_frames == 3  # t = 0, 1/12 and 2/12 s of a 0.25 s episode
    data = json.loads((tmp_path / "run" / "result.json").read_text())
    assert data["video"] == str(gif)


NUDGE_SOURCE = """
from py_trees.common import Status
from bt_manip.framework.manifest import Manifest
from bt_manip.framework.primitive import Primitive

class Nudge(Primitive):
    manifest = Manifest(name="Nudge", summary="A plugin primitive.")
    def on_running(self):
        return Status.SUCCESS
"""

USES_NUDGE = """\
format: 1
trees:
  nudging:
    Sequence:
      memory: true
      children:
        - Nudge
"""


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """Fake distributions on sys.path, seen by the default registry and tree catalogue."""
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv(AUTOLOAD_ENV, raising=False)
    default_registry.cache_clear()
    default_catalogue.cache_clear()
    yield tmp_path
    default_registry.cache_clear()
    default_catalogue.cache_clear()
    for name in [m for m in sys.modules if m.startswith(("acme_nudge", "bt_manip_bad_plugins"))]:
        del sys.modules[name]


def two_nudges(root):
    """acme-prims and other-prims both declare Nudge; acme-prims also ships a tree using it."""
    make_distribution(
        root,
        "acme-prims",
        "1.2",
        {
            "bt_manip.primitives": {"Nudge": "acme_nudge:Nudge"},
            "bt_manip.trees": {"nudging": "acme_nudge:nudging.yaml"},
        },
        {"acme_nudge.__init__": NUDGE_SOURCE},
    )
    (root / "acme_nudge" / "nudging.yaml").write_text(USES_NUDGE)
    make_distribution(
        root, "other-prims", "0.3", {"bt_manip.primitives": {"Nudge": "other_nudge:Nudge"}}
    )


def test_duplicate_plugin_name_fails_only_trees_that_use_it(installed, capsys):
    two_nudges(installed)
    assert main(["validate", "level1", "level4"]) == 0  # stock trees are not affected
    capsys.readouterr()
    assert main(["validate", "nudging"]) == 1
    out = capsys.readouterr().out
    assert "nudging.yaml:7 [nudging/Nudge]: primitive name 'Nudge' is provided by both" in out
    assert "'acme-prims 1.2' and 'other-prims 0.3'" in out and "--prefer Nudge=acme-prims" in out
    assert main(["primitives"]) == 1
    captured = capsys.readouterr()
    rows = [line.split() for line in captured.out.splitlines() if line.startswith("Nudge")]
    assert [row[1:3] for row in rows] == [["CONFLICT", "acme-prims"], ["CONFLICT", "other-prims"]]
    assert "Grasp" in captured.out and "provided by both" in captured.err
    # the CLI chooses
    assert main(["--prefer", "Nudge=acme-prims", "validate", "nudging"]) == 0
    assert "nudging: ok" in capsys.readouterr().out
    assert main(["--plugin-deny", "other-prims", "describe", "Nudge"]) == 0
    assert "provided by: acme-prims 1.2 (acme_nudge:Nudge)" in capsys.readouterr().out
    assert main(["--prefer", "Nudge", "validate", "nudging"]) == 1
    assert "--prefer must be NAME=DISTRIBUTION" in capsys.readouterr().err


def test_plugin_trees_are_named_and_listed(installed, capsys):
    two_nudges(installed)
    assert main(["trees"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()}
    assert rows["nudging"][1:4] == ["acme-prims", "1.2", "acme_nudge/nudging.yaml"]
    assert rows["level2"][1] == "bt-manip" and rows["level2"][3] == "bt_manip.trees/level2.yaml"
    assert main(["--prefer", "Nudge=acme-prims", "show", "nudging"]) == 0
    assert "--> Nudge" in capsys.readouterr().out


def test_disabled_autoload_says_so_in_unknown_type_errors(installed, monkeypatch, capsys):
    two_nudges(installed)
    tree_file = installed / "uses_nudge.yaml"
    tree_file.write_text(USES_NUDGE)
    monkeypatch.setenv(AUTOLOAD_ENV, "1")
    assert main(["validate", str(tree_file)]) == 1
    out = capsys.readouterr().out
    assert "unknown node type 'Nudge'" in out
    assert f"provided by acme-prims 1.2, but {AUTOLOAD_ENV} is set" in out
    assert main(["validate", "nudging"]) == 1  # the plugin's tree is not read either
    assert f"{AUTOLOAD_ENV} is set" in capsys.readouterr().out
    assert main(["--plugin-allow", "acme-prims", "validate", "nudging"]) == 0


def test_debug_validate_prints_a_broken_plugins_traceback(installed, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(BAD_PLUGINS))
    uses = BAD_PLUGINS.parent / "plugin_trees" / "uses_broken_import.yaml"
    assert main(["validate", str(uses)]) == 1
    out = capsys.readouterr().out
    assert "simulated import failure" in out and "Traceback" not in out
    assert main(["--debug", "validate", str(uses)]) == 1
    out = capsys.readouterr().out
    assert "Traceback (most recent call last)" in out
    assert "broken_import.py" in out and "RuntimeError: simulated import failure" in out


def test_one_main_and_its_entry_point():
    from bt_manip.cli import evaluation

    assert not hasattr(evaluation, "main")
    [script] = importlib.metadata.entry_points(group="console_scripts", name="bt-manip")
    assert script.value == "bt_manip.cli.main:main"


def test_eval_refuses_plugin_choices_it_cannot_pass_on(tmp_path, capsys):
    args = ["--prefer", "Nudge=acme", "eval", "--episodes", "1", "--out", str(tmp_path)]
    assert main(args) == 1
    assert "eval does not take --plugin-allow, --plugin-deny or --prefer" in capsys.readouterr().err


def test_run_takes_a_tree_built_in_python(tmp_path):
    from bt_manip.episodes.episode import run
    from bt_manip.framework.spec import P, ref, sequence, tree

    spec = tree("mine", sequence(P.Grasp(), P.Reposition(target=ref("goal_pose")), memory=True))
    result = run(spec, level=1, duration_s=0.05, out=tmp_path / "mine")
    assert result.steps == 50 and result.error is None
    data = json.loads((tmp_path / "mine" / "result.json").read_text())
    assert data["tree"] == "<TreeSpec mine>" and data["timeline"][0]["path"] == "mine"
    assert (tmp_path / "mine" / "trajectory.npz").is_file()
    assert (tmp_path / "mine" / "events.jsonl").read_text().startswith('{"t": 0.0')


def test_robot_platform_without_robot_fingers_is_one_line(tmp_path, capsys):
    goal = tmp_path / "goal.json"
    goal.write_text(
        '{"difficulty": 3, "goal": {"position": [0.05, 0, 0.05], "orientation": [0, 0, 0, 1]}}'
    )
    assert (
        main(["run", "--platform", "robot", "--goal", str(goal), "--out", str(tmp_path / "r")]) == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and "robot_fingers is not installed" in err[0] and "not from PyPI" in err[0]
    )
    assert not (tmp_path / "r" / "result.json").exists()


def test_robot_platform_needs_a_goal_file(tmp_path, capsys):
    assert main(["run", "--platform", "robot", "--level", "3", "--out", str(tmp_path / "r")]) == 1
    assert "--goal" in capsys.readouterr().err
