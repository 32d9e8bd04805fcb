"""Figures of docs/reliability.md from evaluation directories (a report, not a test).

Reads directories written by ``bt-manip eval`` and prints one JSON object (``--markdown`` adds
the tables of docs/reliability.md):

* ``limits``: ``bt_manip.episodes.check.check_run`` on every episode's trajectory.npz (torque, joint
  position and velocity limits at every 1 kHz step): episodes checked, episodes failing, the
  largest |torque| [N m] and the smallest joint-limit margin [rad] seen.
* ``exceptions``: per directory, episodes whose tree raised (``node_error``) or whose worker
  failed (``failed``), and the tree statuses at the end.
* ``noise`` (``--noisy`` with ``--clean``): per level the medians, success rates and summed
  scores of the noisy and the clean runs over the seeds both have, and the score loss
  ``(sum noisy - sum clean) / |sum clean|`` (negative scores: a loss is a more negative sum).
* ``drops`` (``--drops``, any number of directories): per episode when the knock fired, whether
  the cuboid was lifted at that moment (true height before the knock more than 3 mm above
  resting), and whether it ended at the goal (the evaluation's success criterion); the recovery
  rate over all drops and over drops of a lifted cuboid.

Run: ``python bench/reliability.py --noisy evals/noise-2-2 --clean evals/clean --drops
evals/drop-15-60 evals/drop-3-10 --markdown``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.episodes.check import check_run
from bt_manip.episodes.run_dir import SUMMARY_FILE, TRAJECTORY_FILE, read_result
from bt_manip.task.cuboid import RESTING_HEIGHT_M

#: A cuboid this far above its resting height when the knock fires counts as lifted [m].
LIFTED_MARGIN_M = 0.003


def _summary(directory: Path) -> dict[str, Any]:
    path = directory / SUMMARY_FILE
    if not path.is_file():
        raise SystemExit(f"reliability: {path}: no such file (run bt-manip eval first)")
    return json.loads(path.read_text())


def _result(directory: Path, episode: dict[str, Any]) -> dict[str, Any]:
    return read_result(directory / episode["dir"])


def limits(directories: list[Path]) -> dict[str, Any]:
    """``check_run`` over every episode of every directory."""
    checked, failing, max_torque, min_margin = 0, [], 0.0, np.inf
    for directory in directories:
        for episode in _summary(directory)["episodes"]:
            run = directory / episode["dir"]
            report = check_run(run)
            checked += 1
            if not report.ok:
                failing.append(str(run))
            with np.load(run / TRAJECTORY_FILE) as data:
                max_torque = max(max_torque, float(np.abs(data["torque"]).max()))
                if "joint_position" in data:
                    from bt_manip.control.robot import JOINT_LOWER_LIMITS, JOINT_UPPER_LIMITS

                    q = data["joint_position"]
                    margin = np.minimum(q - JOINT_LOWER_LIMITS, JOINT_UPPER_LIMITS - q).min()
                    min_margin = min(min_margin, float(margin))
    return {
        "episodes_checked": checked,
        "episodes_failing": failing,
        "max_abs_torque_nm": max_torque,
        "min_joint_limit_margin_rad": min_margin,
    }


def exceptions(directory: Path) -> dict[str, Any]:
    """Raised trees, failed workers and end statuses of one evaluation directory."""
    summary = _summary(directory)
    statuses: dict[str, int] = {}
    for episode in summary["episodes"]:
        status = str(episode.get("tree_status"))
        statuses[status] = statuses.get(status, 0) + 1
    return {
        "episodes": len(summary["episodes"]),
        "node_errors": [e["dir"] for e in summary["episodes"] if e.get("node_error")],
        "failed": summary.get("failed", []),
        "tree_status": statuses,
    }


def noise(noisy_dir: Path, clean_dir: Path) -> dict[str, Any]:
    """Noisy against clean scores on the seeds both directories have."""
    noisy = {(e["level"], e["seed"]): e for e in _summary(noisy_dir)["episodes"]}
    clean = {(e["level"], e["seed"]): e for e in _summary(clean_dir)["episodes"]}
    common = sorted(set(noisy) & set(clean))
    levels: dict[str, Any] = {}
    for level in sorted({key[0] for key in common}):
        keys = [key for key in common if key[0] == level]
        noisy_scores = [noisy[key]["score"] for key in keys]
        clean_scores = [clean[key]["score"] for key in keys]
        levels[str(level)] = {
            "episodes": len(keys),
            "median_noisy": float(np.median(noisy_scores)),
            "median_clean": float(np.median(clean_scores)),
            "success_noisy": sum(bool(noisy[key]["success"]) for key in keys),
            "success_clean": sum(bool(clean[key]["success"]) for key in keys),
            "sum_noisy": float(np.sum(noisy_scores)),
            "sum_clean": float(np.sum(clean_scores)),
            "worst_noisy": min(noisy_scores),
        }
        levels[str(level)]["loss"] = _loss(levels[str(level)])
    total = {
        "episodes": len(common),
        "sum_noisy": float(sum(noisy[key]["score"] for key in common)),
        "sum_clean": float(sum(clean[key]["score"] for key in common)),
    }
    total["loss"] = _loss(total)
    return {"levels": levels, "total": total}


def _loss(entry: dict[str, Any]) -> float:
    """Fractional score loss of the noisy runs (positive: worse than clean)."""
    return (entry["sum_clean"] - entry["sum_noisy"]) / abs(entry["sum_clean"])


def drops(directories: list[Path]) -> dict[str, Any]:
    """Per drop episode: when, whether the cuboid was lifted, whether it ended at the goal."""
    episodes = []
    for directory in directories:
        for episode in _summary(directory)["episodes"]:
            fault = _result(directory, episode)["faults"]
            drop = fault.get("drop") or {}
            before = drop.get("pose_before", {}).get("position")
            episodes.append(
                {
                    "dir": str(directory / episode["dir"]),
                    "level": episode["level"],
                    "fired_at_s": drop.get("fired_at_s"),
                    "lifted": before is not None and before[2] > RESTING_HEIGHT_M + LIFTED_MARGIN_M,
                    "displacement_mm": None
                    if drop.get("displacement_m") is None
                    else drop["displacement_m"] * 1e3,
                    "recovered": bool(episode["success"]),
                    "score": episode["score"],
                }
            )
    fired = [e for e in episodes if e["fired_at_s"] is not None]
    lifted = [e for e in fired if e["lifted"]]
    return {
        "episodes": len(episodes),
        "fired": len(fired),
        "recovered": sum(e["recovered"] for e in fired),
        "lifted": len(lifted),
        "lifted_recovered": sum(e["recovered"] for e in lifted),
        "recovery_rate": sum(e["recovered"] for e in fired) / len(fired) if fired else None,
        "lifted_recovery_rate": sum(e["recovered"] for e in lifted) / len(lifted)
        if lifted
        else None,
        "per_episode": episodes,
    }


def markdown(report: dict[str, Any]) -> str:
    """The tables of docs/reliability.md."""
    lines = []
    if "noise" in report:
        lines += [
            "| level | episodes | median noisy | median clean | success noisy | success clean "
            "| loss |",
            "|---|---|---|---|---|---|---|",
        ]
        for level, entry in report["noise"]["levels"].items():
            lines.append(
                f"| {level} | {entry['episodes']} | {entry['median_noisy']:.0f} | "
                f"{entry['median_clean']:.0f} | {entry['success_noisy']}/{entry['episodes']} | "
                f"{entry['success_clean']}/{entry['episodes']} | {100 * entry['loss']:.1f} % |"
            )
        total = report["noise"]["total"]
        lines.append(
            f"| all | {total['episodes']} | | | | | **{100 * total['loss']:.1f} %** "
            f"({total['sum_noisy']:.0f} vs {total['sum_clean']:.0f}) |"
        )
    if "drops" in report:
        d = report["drops"]
        lines += [
            "",
            "| level | fired at [s] | lifted | displacement [mm] | ended at goal | score |",
            "|---|---|---|---|---|---|",
        ]
        for e in d["per_episode"]:
            shift = "-" if e["displacement_mm"] is None else f"{e['displacement_mm']:.0f}"
            fired = "-" if e["fired_at_s"] is None else f"{e['fired_at_s']:.1f}"
            lines.append(
                f"| {e['level']} | {fired} | {'yes' if e['lifted'] else 'no'} | {shift} | "
                f"{'yes' if e['recovered'] else 'NO'} | {e['score']:.0f} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noisy", type=Path, help="evaluation with --pose-noise")
    parser.add_argument("--clean", type=Path, help="evaluation without faults, same seeds")
    parser.add_argument("--drops", type=Path, nargs="*", default=[], help="evaluations with drops")
    parser.add_argument("--markdown", action="store_true", help="also print the tables")
    args = parser.parse_args(argv)
    directories = [d for d in (args.noisy, args.clean, *args.drops) if d is not None]
    if not directories:
        parser.error("give at least one evaluation directory")
    report: dict[str, Any] = {
        "exceptions": {str(d): exceptions(d) for d in directories},
        "limits": limits(directories),
    }
    if args.noisy is not None and args.clean is not None:
        report["noise"] = noise(args.noisy, args.clean)
    if args.drops:
        report["drops"] = drops(args.drops)
    print(json.dumps(report, indent=1))
    if args.markdown:
        print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
