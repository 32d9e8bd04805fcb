"""Pictures of episodes and evaluations (matplotlib, headless Agg backend).

* :func:`plot_run` — one episode directory (``result.json`` + ``trajectory.npz``, as
  ``bt-manip run`` writes them): position error (xy distance and height error, mm) and long-axis
  orientation error (deg) against simulation time, with the primitives' phases from the
  timeline shaded and labelled.
* :func:`plot_eval` — one evaluation directory (``summary.json``): the score distribution per
  level as a box plot with every episode as a dot, medians annotated, and the weighted total.

Errors are computed from the true object pose recorded every physics step (world frame):
``xy`` = horizontal distance to the goal, ``z`` = height minus goal height (signed), long-axis
error = :func:`bt_manip.task.goals.long_axis_angle_error` (scored only at level 4).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402 - the backend must be chosen first
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from bt_manip.control.robot import TIME_STEP_S  # noqa: E402 - the recorded physics step
from bt_manip.episodes.run_dir import (  # noqa: E402
    ERRORS_PLOT_FILE,
    SCORES_PLOT_FILE,
    SUMMARY_FILE,
    load_run,
)
from bt_manip.episodes.success import (  # noqa: E402
    SUCCESS_AXIS_TOLERANCE_DEG,
    SUCCESS_POSITION_TOLERANCE_M,
)

__all__ = ["Phase", "error_series", "load_run", "plot_eval", "plot_run", "primitive_phases"]

MAX_PLOT_POINTS = 4000
"""Trajectories are decimated to at most this many points per curve."""

_PHASE_COLOURS = ("#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#b07aa1", "#76b7b2", "#edc948")


@dataclass(frozen=True)
class Phase:
    """One run of one primitive: ``label`` from ``start_s`` to ``end_s`` [s], ending ``status``."""

    label: str
    path: str
    start_s: float
    end_s: float
    status: str


# --------------------------------------------------------------------------- errors


def error_series(
    result: dict[str, Any], trajectory: dict[str, NDArray]
) -> dict[str, NDArray[np.float64]]:
    """Per-step errors: ``t`` [s], ``xy_mm``, ``z_mm`` (signed), ``axis_deg``."""
    goal = result["goal"]
    position = np.asarray(trajectory["object_position"], dtype=float)
    orientation = np.asarray(trajectory["object_orientation"], dtype=float)
    goal_position = np.asarray(goal["position"], dtype=float)
    delta = position - goal_position
    goal_axis = _long_axes(np.asarray(goal["orientation"], dtype=float)[None, :])[0]
    axes = _long_axes(orientation)
    cosine = np.clip(axes @ goal_axis, -1.0, 1.0)
    return {
        "t": (np.arange(len(position)) + 1) * TIME_STEP_S,
        "xy_mm": 1000.0 * np.linalg.norm(delta[:, :2], axis=1),
        "z_mm": 1000.0 * delta[:, 2],
        "axis_deg": np.degrees(np.arccos(cosine)),
    }


def _long_axes(quaternions: NDArray[np.float64]) -> NDArray[np.float64]:
    """World-frame long axes (object y) of (N, 4) xyzw quaternions, vectorised."""
    q = quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True)
    x, y, z, w = q.T
    # Second column of the rotation matrix.
    return np.stack([2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)], axis=1)


def primitive_phases(result: dict[str, Any], end_s: float) -> list[Phase]:
    """The timeline entries of action primitives (not conditions or composites), in time order.

    Which paths are primitives is found by rebuilding the episode's tree (``result["tree"]``)
    with the installed registry; if that fails, every timeline leaf (a path that is no other
    entry's parent) counts. Entries still running at the end close at ``end_s``.
    """
    timeline = result.get("timeline") or []
    action_paths = _action_paths(result.get("tree"))
    if action_paths is None:
        paths = {entry["path"] for entry in timeline}
        action_paths = {p for p in paths if not any(other.startswith(p + "/") for other in paths)}
    phases = []
    for entry in timeline:
        if entry["path"] not in action_paths:
            continue
        end = entry.get("end_s")
        phases.append(
            Phase(
                label=entry["path"].rsplit("/", 1)[-1],
                path=entry["path"],
                start_s=float(entry["start_s"]),
                end_s=float(end_s if end is None else end),
                status=str(entry.get("status")),
            )
        )
    return sorted(phases, key=lambda p: (p.start_s, p.end_s))


def _action_paths(tree: str | None) -> set[str] | None:
    if not tree:
        return None
    try:
        from bt_manip.framework.build import build
        from bt_manip.framework.registry import default_registry
        from bt_manip.framework.tree_catalogue import load_tree

        built = build(load_tree(tree), default_registry())
        return {leaf.node_path for leaf in built.leaves() if leaf.kind == "action"}
    except Exception:  # noqa: BLE001 - any failure falls back to the timeline's leaves
        return None


def _decimate(n: int) -> slice:
    return slice(None, None, max(1, n // MAX_PLOT_POINTS))


# --------------------------------------------------------------------------- run plot


def plot_run(run_dir: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> Path:
    """Write the error-against-time PNG of an episode directory; return its path.

    Args:
        run_dir: directory with ``result.json`` and ``trajectory.npz``.
        out: PNG path; default ``run_dir/errors.png``.
    """
    directory = Path(run_dir)
    result, trajectory = load_run(directory)
    series = error_series(result, trajectory)
    t = series["t"]
    end_s = float(t[-1]) if len(t) else float(result.get("duration_s") or 0.0)
    level = result.get("difficulty")
    phases = primitive_phases(result, end_s)

    fig, (ax_pos, ax_rot) = plt.subplots(
        2,
        1,
        figsize=(10, 6.4),
        sharex=True,
        gridspec_kw={"height_ratios": [3, 2]},
        layout="constrained",
    )
    keep = _decimate(len(t))
    ax_pos.plot(t[keep], series["xy_mm"][keep], color="#1f3b73", lw=1.6, label="xy distance")
    ax_pos.plot(t[keep], series["z_mm"][keep], color="#c0392b", lw=1.6, label="z error (signed)")
    ax_pos.axhline(0.0, color="0.3", lw=0.8)
    band_mm = 1000.0 * SUCCESS_POSITION_TOLERANCE_M
    ax_pos.axhspan(-band_mm, band_mm, color="0.85", alpha=0.5, lw=0, zorder=0)
    ax_pos.set_ylabel("position error [mm]")
    ax_pos.legend(loc="upper right", fontsize=9, framealpha=0.9)
    ax_pos.grid(alpha=0.3)

    ax_rot.plot(t[keep], series["axis_deg"][keep], color="#6c3483", lw=1.6)
    ax_rot.axhspan(0, SUCCESS_AXIS_TOLERANCE_DEG, color="0.85", alpha=0.5, lw=0, zorder=0)
    ax_rot.set_ylim(0, 185)
    ax_rot.set_yticks([0, 45, 90, 135, 180])
    scored = "" if level == 4 else f"  (not scored at level {level})"
    ax_rot.set_ylabel("long-axis error [deg]")
    ax_rot.set_title(f"long-axis orientation error{scored}", fontsize=10, loc="left")
    ax_rot.set_xlabel("simulation time [s]")
    ax_rot.grid(alpha=0.3)
    ax_rot.set_xlim(0, max(end_s, 1e-3))

    legend = _shade_phases((ax_pos, ax_rot), phases, end_s)
    if legend:
        fig.legend(
            handles=legend,
            loc="outside lower center",
            ncol=min(len(legend), 6),
            fontsize=9,
            frameon=False,
            title="primitive phases (shaded; thin lines: phases shorter than 0.5% of the run)",
            title_fontsize=8,
        )

    errors = _final_errors_text(series, level)
    fig.suptitle(
        f"level {level}, seed {result.get('seed')}: score {result.get('score', float('nan')):.1f}"
        f", tree {result.get('tree_status')}\n{errors}",
        fontsize=11,
    )
    path = Path(out) if out is not None else directory / ERRORS_PLOT_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _final_errors_text(series: dict[str, NDArray], level: Any) -> str:
    if not len(series["t"]):
        return "no trajectory recorded"
    text = (
        f"final: xy {series['xy_mm'][-1]:.1f} mm, z {series['z_mm'][-1]:+.1f} mm, "
        f"long axis {series['axis_deg'][-1]:.1f} deg"
    )
    tolerances = f"{1000 * SUCCESS_POSITION_TOLERANCE_M:g} mm / {SUCCESS_AXIS_TOLERANCE_DEG:g} deg"
    return text + f"   (grey bands: success tolerance {tolerances})"


def _shade_phases(axes: tuple[Any, ...], phases: list[Phase], end_s: float) -> list[Patch]:
    """Shade each phase in every axis, label wide ones; return legend handles per label."""
    colours: dict[str, str] = {}
    for phase in phases:
        colours.setdefault(phase.label, _PHASE_COLOURS[len(colours) % len(_PHASE_COLOURS)])
    span = max(end_s, 1e-3)
    thin = 0.005 * span
    top = axes[0]
    figure = top.figure
    # Approximate data width of one label character (8 pt bold) on the axes' x scale.
    axes_width_px = figure.get_figwidth() * figure.dpi * 0.88
    char_s = 6.0 * span / axes_width_px
    for phase in phases:
        colour = colours[phase.label]
        width = phase.end_s - phase.start_s
        for ax in axes:
            if width >= thin:
                ax.axvspan(phase.start_s, phase.end_s, color=colour, alpha=0.18, lw=0, zorder=0)
                ax.axvline(phase.start_s, color=colour, alpha=0.5, lw=0.6, zorder=0)
            else:
                ax.axvline(phase.start_s, color=colour, alpha=0.6, lw=0.8, zorder=0)
        failed = "" if phase.status in ("SUCCESS", "RUNNING") else f" ({phase.status.lower()})"
        for text in (phase.label + failed, phase.label):
            if len(text) * char_s <= width:
                top.text(
                    (phase.start_s + phase.end_s) / 2,
                    1.01,
                    text,
                    transform=top.get_xaxis_transform(),
                    ha="center",
                    va="bottom",
                    fontsize=8,
                    color=colour,
                    fontweight="bold",
                )
                break
    return [Patch(facecolor=c, alpha=0.45, label=label) for label, c in colours.items()]


# --------------------------------------------------------------------------- eval plot


def plot_eval(eval_dir: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> Path:
    """Write the per-level score distribution PNG of an evaluation directory; return its path.

    Args:
        eval_dir: directory with ``summary.json`` (from
        :func:`bt_manip.episodes.evaluation.evaluate`).
        out: PNG path; default ``eval_dir/scores.png``.
    """
    from bt_manip.episodes.summary import read_summary

    directory = Path(eval_dir)
    summary = read_summary(directory)
    levels = sorted(int(level) for level in summary["levels"])
    scores = [list(summary["levels"][str(level)]["scores"]) for level in levels]
    if not any(scores):
        raise ValueError(f"{directory / SUMMARY_FILE}: no finished episodes to plot")

    fig, ax = plt.subplots(figsize=(max(5.0, 1.9 * len(levels) + 2.0), 5.2))
    positions = np.arange(1, len(levels) + 1)
    filled = [(p, s) for p, s in zip(positions, scores, strict=True) if s]
    ax.boxplot(
        [s for _, s in filled],
        positions=[p for p, _ in filled],
        widths=0.5,
        showfliers=False,
        medianprops={"color": "#c0392b", "lw": 2},
        boxprops={"color": "0.35"},
        whiskerprops={"color": "0.35"},
        capprops={"color": "0.35"},
    )
    rng = np.random.default_rng(0)  # jitter only; fixed so the picture is reproducible
    for position, values in filled:
        jitter = rng.uniform(-0.14, 0.14, size=len(values))
        ax.scatter(position + jitter, values, s=16, color="#1f3b73", alpha=0.65, zorder=3, lw=0)
    for position, level in zip(positions, levels, strict=True):
        stats = summary["levels"][str(level)]
        if stats.get("median") is None:
            continue
        ax.annotate(
            f"median {stats['median']:.0f}",
            xy=(position + 0.27, stats["median"]),
            xytext=(4, 0),
            textcoords="offset points",
            va="center",
            fontsize=9,
            color="#c0392b",
        )
    labels = []
    for level in levels:
        stats = summary["levels"][str(level)]
        rate = stats.get("success_rate")
        success = "" if rate is None else f", {100 * rate:.0f}% success"
        labels.append(f"level {level}\n(n = {stats['episodes']}{success})")
    ax.set_xticks(positions, labels)
    ax.set_xlim(0.4, len(levels) + 0.9)
    ax.set_ylabel("episode score (higher is better)")
    ax.grid(axis="y", alpha=0.3)
    config = summary.get("config", {})
    total = summary.get("weighted_total")
    total_text = "n/a" if total is None else f"{total:.0f}"
    ax.set_title(
        f"scores per level (seed {config.get('seed')}, {config.get('duration_s')} s episodes)\n"
        f"weighted total sum(level x median) = {total_text}",
        fontsize=11,
    )
    fig.tight_layout()
    path = Path(out) if out is not None else directory / SCORES_PLOT_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
