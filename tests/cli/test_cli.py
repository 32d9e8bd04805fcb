"""The bt-manip CLI: validate exit codes, listings, show formats, errors without tracebacks."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from bt_manip.cli.main import main
from bt_manip.framework.registry import default_registry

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
    assert "bt-manip 0.1.0" in out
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
    out = capsys.readouterr().out
    assert "recover from drops" in out and "Reposition" in out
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
