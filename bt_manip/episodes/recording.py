"""Rerun recordings of an episode, built from its run directory.

:func:`save_recording` reads what ``bt-manip run`` wrote (``result.json``, ``trajectory.npz``,
``events.jsonl`` and, with ``--rerun``, ``telemetry.npz``) and writes an ``.rrd`` file that
``rerun FILE.rrd`` (or the web viewer) opens; :func:`log_episode` logs the same into any
:class:`rerun.RecordingStream` (``bt-manip view`` spawns a viewer with it). Nothing is logged
during the 1 kHz loop: the recording is built afterwards, so the loop only pays for the
telemetry hook (:mod:`bt_manip.episodes.telemetry`).

Everything is on the ``sim_time`` timeline (simulation time, a duration in seconds), sampled
at ``rate_hz`` (default 100 Hz). Entities, world frame (the robot's ``base_link``), metres,
quaternions xyzw:

=================================  ============================================================
entity                             what
=================================  ============================================================
``world/robot/trifingerpro/...``   the TriFingerPro of robot-properties-fingers' URDF (visual
                                   and collision meshes; ``package://`` paths resolved to the
                                   installed package); joints animated by
``world/robot/joints/<joint>``     one Transform3D per revolute joint, from
                                   ``trajectory.npz``'s ``joint_position``
``world/robot/base_link``          static: ties the URDF's root frame to ``world``
``world/cuboid``                   the cuboid, true pose (red box, 2 x 8 x 2 cm)
``world/goal``                     the goal pose (green translucent box, static)
``world/estimate``                 the camera pose estimate (grey ghost box; telemetry)
``world/tips``                     fingertip positions (telemetry, else forward kinematics)
``world/targets``                  commanded tip positions (telemetry)
``world/forces``                   commanded contact forces as arrows from the tips,
                                   ``FORCE_SCALE_M_PER_N`` metres per newton (telemetry)
``tree/log``                       status changes of the tree: ``node path: STATUS (reason)``
``errors/xy_mm``                   horizontal distance to the goal [mm]
``errors/z_mm``                    height error (signed) [mm]
``errors/axis_deg``                long-axis angle to the goal's [deg] (scored at level 4)
``score``                          running score, minus the cost summed so far
``torque/finger_<k>/<joint>``      torque sent to each joint [N m], per finger 0, 120, 240
=================================  ============================================================

Without ``telemetry.npz`` (a run made without ``--rerun``) the recording has no estimate,
targets or forces; the tips come from forward kinematics and the score from re-evaluating the
task's cost on the 1 kHz trajectory.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

RERUN_VERSIONS = ">=0.46,<0.47"
"""The rerun-sdk versions whose logging and read-back API this module is tested with."""
INSTALL_HINT = "pip install -e '.[viz]' (rerun-sdk" + RERUN_VERSIONS + ")"
TIMELINE = "sim_time"
DEFAULT_RATE_HZ = 100.0
FORCE_SCALE_M_PER_N = 0.1
"""Arrow length per newton of commanded contact force [m/N] (0.5 N is a 5 cm arrow)."""
CUBOID_RGBA = (217, 38, 26, 255)
GOAL_RGBA = (40, 220, 70, 90)
ESTIMATE_RGBA = (200, 200, 200, 70)
TIP_RGB = (30, 120, 255)
TARGET_RGB = (255, 200, 0)
FORCE_RGB = (255, 80, 200)
EYE_POSITION_M = (0.3, -0.5, 0.3)
EYE_TARGET_M = (0.0, 0.0, 0.06)
"""Where the 3D view looks from and at, world frame [m] (like the GIF's camera)."""
FINGERS = ("finger_0", "finger_120", "finger_240")
_STATUS_LEVEL = {"FAILURE": "WARN", "HALTED": "WARN", "ERROR": "ERROR", "WARNING": "WARN"}


def import_rerun() -> Any:
    """``rerun``, or ``ValueError`` with the one-line install hint when it is missing."""
    try:
        import rerun
    except ImportError:
        raise ValueError(f"Rerun recordings need rerun-sdk: {INSTALL_HINT}") from None
    return rerun


def rerun_executable() -> str:
    """Path of the ``rerun`` viewer binary that rerun-sdk ships (``RERUN_CLI_PATH`` overrides
    it), to run directly: ``python -m rerun`` runs it as a child, which would outlive a
    terminated wrapper."""
    import_rerun()
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    import rerun_cli

    folder = Path(rerun_cli.__file__).resolve().parent
    bundled = folder / "Rerun.app" / "Contents" / "MacOS" / "Rerun"
    if bundled.exists():
        return str(bundled)
    return str(folder / ("rerun.exe" if os.name == "nt" else "rerun"))


def resolved_urdf(directory: str | os.PathLike[str]) -> Path:
    """Write the TriFingerPro URDF into ``directory`` with its ``package://`` mesh paths made
    absolute paths into the installed robot-properties-fingers package; return its path."""
    import robot_properties_fingers

    from bt_manip.control.kinematics import trifingerpro_urdf_path

    package = Path(robot_properties_fingers.__file__).resolve().parent
    text = trifingerpro_urdf_path().read_text(encoding="utf-8")
    text = text.replace("package://robot_properties_fingers/", f"{package.as_posix()}/")
    if "package://" in text:
        raise ValueError("trifingerpro.urdf: a package:// path outside robot_properties_fingers")
    path = Path(directory) / "trifingerpro.urdf"
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- reading the run
def read_run(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Everything a recording needs from an episode directory.

    Returns:
        ``result`` (result.json), ``trajectory`` (arrays), ``events`` (list of dicts, empty if
        events.jsonl is missing), ``telemetry`` (arrays or ``None``).

    Raises:
        ValueError: a file is missing or malformed (the message names it).
    """
    from bt_manip.episodes.plotting import load_run
    from bt_manip.episodes.telemetry import TELEMETRY_FILE, read_telemetry

    directory = Path(run_dir)
    if not directory.is_dir():
        raise ValueError(f"{directory}: not a run directory")
    result, trajectory = load_run(directory)
    joints = trajectory.get("joint_position")
    if joints is None or joints.ndim != 2 or joints.shape[1] != 9:
        raise ValueError(f"{directory / 'trajectory.npz'}: missing or malformed 'joint_position'")
    events: list[dict[str, Any]] = []
    events_path = directory / "events.jsonl"
    if events_path.exists():
        for number, line in enumerate(events_path.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                raise ValueError(f"{events_path}:{number}: not a JSON line") from None
            if isinstance(event, dict) and isinstance(event.get("t"), int | float):
                events.append(event)
    telemetry_path = directory / TELEMETRY_FILE
    telemetry = read_telemetry(telemetry_path) if telemetry_path.exists() else None
    return {"result": result, "trajectory": trajectory, "events": events, "telemetry": telemetry}


# --------------------------------------------------------------------------- logging
def blueprint() -> Any:
    """The default layout: the 3D scene; errors, score and torques against time; the tree log."""
    rr = import_rerun()
    rrb = rr.blueprint
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                name="scene",
                origin="/world",
                eye_controls=rrb.EyeControls3D(
                    position=EYE_POSITION_M, look_target=EYE_TARGET_M, eye_up=(0.0, 0.0, 1.0)
                ),
                overrides={
                    "/world/robot/trifingerpro/collision_geometries": rrb.EntityBehavior(
                        visible=False
                    )
                },
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="errors [mm, deg]", origin="/errors"),
                rrb.TimeSeriesView(name="score", origin="/score"),
                rrb.TimeSeriesView(name="joint torques [N m]", origin="/torque"),
                rrb.TextLogView(name="tree", origin="/tree"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def log_episode(
    rec: Any, run_dir: str | os.PathLike[str], rate_hz: float = DEFAULT_RATE_HZ
) -> dict[str, Any]:
    """Log the episode in ``run_dir`` into the recording stream ``rec``; return a summary.

    Args:
        rec: a :class:`rerun.RecordingStream` with its sink set (file, viewer, ...).
        run_dir: an episode directory written by ``bt-manip run``.
        rate_hz: sample rate of the animated entities and scalars [Hz of simulation time];
            at most 1000 (the trajectory's rate).

    Returns:
        ``samples`` (rows logged per series), ``end_s`` (last time [s]), ``telemetry`` (bool).

    Raises:
        ValueError: bad ``rate_hz`` or a malformed run directory.
    """
    rr = import_rerun()
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, int | float) or not rate_hz > 0:
        raise ValueError(f"rate_hz must be a number > 0, got {rate_hz!r}")
    run = read_run(run_dir)
    result, trajectory, telemetry = run["result"], run["trajectory"], run["telemetry"]
    from bt_manip.episodes.plotting import TIME_STEP_S, error_series
    from bt_manip.task.cuboid import HALF_SIZE_M

    every = max(1, round(1.0 / (rate_hz * TIME_STEP_S)))
    n = len(trajectory["object_position"])
    rows = np.arange(every - 1, n, every)  # row i is the state after step i, at (i + 1) dt
    if n and (not len(rows) or rows[-1] != n - 1):
        rows = np.append(rows, n - 1)
    times = (rows + 1) * TIME_STEP_S
    index = [rr.TimeColumn(TIMELINE, duration=times)]

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    # The URDF's frames hang from its root link, base_link, which is the world frame: tie it to
    # the frame of the `world` entity so that the boxes and points share the robot's frame.
    rec.log(
        "world/robot/base_link",
        rr.Transform3D(parent_frame="tf#/world", child_frame="base_link"),
        static=True,
    )
    _log_robot(rr, rec, trajectory["joint_position"][rows], index)
    # the cuboid, true pose
    half = [float(v) for v in HALF_SIZE_M]
    rec.log(
        "world/cuboid",
        rr.Boxes3D(half_sizes=[half], colors=[CUBOID_RGBA], fill_mode="solid"),
        static=True,
    )
    rec.send_columns(
        "world/cuboid",
        indexes=index,
        columns=rr.Transform3D.columns(
            translation=trajectory["object_position"][rows],
            quaternion=trajectory["object_orientation"][rows],
        ),
    )
    goal = result["goal"]
    rec.log(
        "world/goal",
        rr.Boxes3D(
            half_sizes=[half],
            centers=[goal["position"]],
            quaternions=[rr.Quaternion(xyzw=goal["orientation"])],
            colors=[GOAL_RGBA],
            fill_mode="solid",
        ),
        static=True,
    )
    # tree log
    _log_events(rr, rec, run["events"])
    # scalars
    errors = error_series(result, trajectory)
    for name, key in (
        ("xy_mm", "xy_mm"),
        ("z_mm", "z_mm"),
        ("axis_deg", "axis_deg"),
    ):
        rec.send_columns(
            f"errors/{name}",
            indexes=index,
            columns=rr.Scalars.columns(scalars=errors[key][rows]),
        )
    torque = np.asarray(trajectory.get("torque", np.zeros((n, 9))), dtype=float)
    joint_labels = ("upper", "middle", "lower")
    for finger, name in enumerate(FINGERS):
        for joint, label in enumerate(joint_labels):
            rec.send_columns(
                f"torque/{name}/{label}",
                indexes=index,
                columns=rr.Scalars.columns(scalars=torque[rows, 3 * finger + joint]),
            )
    if telemetry is not None and len(telemetry["t"]):
        _log_telemetry(rr, rec, telemetry, half)
    else:
        _log_fk_tips(rr, rec, trajectory["joint_position"][rows], index)
        score = -np.cumsum(_costs(result, trajectory))
        rec.send_columns("score", indexes=index, columns=rr.Scalars.columns(scalars=score[rows]))
    return {
        "samples": int(len(rows)),
        "end_s": float(times[-1]) if len(times) else 0.0,
        "telemetry": telemetry is not None,
    }


def _log_robot(rr: Any, rec: Any, joint_positions: NDArray[np.float64], index: list[Any]) -> None:
    """The URDF (static) and its revolute joints animated from ``joint_positions`` (M, 9)."""
    from bt_manip.control.kinematics import TriFingerKinematics

    model = TriFingerKinematics().model
    names = [model.names[i] for i in range(1, model.njoints)]  # the order of q
    with tempfile.TemporaryDirectory(prefix="bt-manip-urdf-") as scratch:
        tree = rr.urdf.UrdfTree.from_file_path(
            resolved_urdf(scratch), entity_path_prefix="world/robot"
        )
        tree.log_to_recording(rec)
    for column, name in enumerate(names):
        joint = tree.get_joint_by_name(name)
        if joint is None:
            raise ValueError(f"trifingerpro.urdf: no joint {name!r}")
        rec.send_columns(
            f"world/robot/joints/{name}",
            indexes=index,
            columns=joint.compute_transform_columns(joint_positions[:, column], clamp=False),
        )


def _log_events(rr: Any, rec: Any, events: list[dict[str, Any]]) -> None:
    """One TextLog per event on ``tree/log`` (node path, status, reason, message)."""
    if not events:
        return
    texts, levels, times = [], [], []
    for event in events:
        status = str(event.get("status", ""))
        reason = event.get("reason")
        text = f"{event.get('path', '?')}: {status}"
        if reason:
            text += f" ({reason})"
        if event.get("message"):
            text += f" - {event['message']}"
        texts.append(text)
        kind = str(event.get("kind", ""))
        levels.append(_STATUS_LEVEL.get(kind.upper(), _STATUS_LEVEL.get(status, "INFO")))
        times.append(float(event["t"]))
    rec.send_columns(
        "tree/log",
        indexes=[rr.TimeColumn(TIMELINE, duration=times)],
        columns=rr.TextLog.columns(text=texts, level=levels),
    )


def _log_telemetry(
    rr: Any, rec: Any, telemetry: dict[str, NDArray[Any]], half: list[float]
) -> None:
    """Tips, targets, force arrows, estimate and score from ``telemetry.npz`` arrays."""
    t = np.asarray(telemetry["t"], dtype=float)
    index = [rr.TimeColumn(TIMELINE, duration=t)]
    m = len(t)
    tips = np.asarray(telemetry["tip_position"], dtype=float).reshape(m * 3, 3)
    targets = np.asarray(telemetry["tip_target"], dtype=float).reshape(m * 3, 3)
    forces = np.asarray(telemetry["tip_force"], dtype=float).reshape(m * 3, 3)
    threes = [3] * m
    rec.log("world/tips", rr.Points3D.from_fields(radii=0.0095, colors=[TIP_RGB]), static=True)
    rec.send_columns(
        "world/tips",
        indexes=index,
        columns=rr.Points3D.columns(positions=tips).partition(threes),
    )
    rec.log("world/targets", rr.Points3D.from_fields(radii=0.003, colors=[TARGET_RGB]), static=True)
    rec.send_columns(
        "world/targets",
        indexes=index,
        columns=rr.Points3D.columns(positions=targets).partition(threes),
    )
    rec.log("world/forces", rr.Arrows3D.from_fields(colors=[FORCE_RGB], radii=0.0015), static=True)
    rec.send_columns(
        "world/forces",
        indexes=index,
        columns=rr.Arrows3D.columns(origins=tips, vectors=FORCE_SCALE_M_PER_N * forces).partition(
            threes
        ),
    )
    position = np.asarray(telemetry["estimate_position"], dtype=float)
    orientation = np.asarray(telemetry["estimate_orientation"], dtype=float)
    known = np.isfinite(position).all(axis=1) & np.isfinite(orientation).all(axis=1)
    if known.any():
        rec.log(
            "world/estimate",
            rr.Boxes3D(half_sizes=[half], colors=[ESTIMATE_RGBA], fill_mode="solid"),
            static=True,
        )
        rec.send_columns(
            "world/estimate",
            indexes=[rr.TimeColumn(TIMELINE, duration=t[known])],
            columns=rr.Transform3D.columns(
                translation=position[known], quaternion=orientation[known]
            ),
        )
    rec.send_columns(
        "score",
        indexes=index,
        columns=rr.Scalars.columns(scalars=np.asarray(telemetry["score"], dtype=float)),
    )


def _log_fk_tips(rr: Any, rec: Any, joint_positions: NDArray[np.float64], index: list[Any]) -> None:
    """Tip positions by forward kinematics of (M, 9) joint positions (no telemetry)."""
    from bt_manip.control.kinematics import TriFingerKinematics

    kinematics = TriFingerKinematics()
    tips = np.array([kinematics.tip_positions(q) for q in joint_positions]).reshape(-1, 3)
    rec.log("world/tips", rr.Points3D.from_fields(radii=0.0095, colors=[TIP_RGB]), static=True)
    rec.send_columns(
        "world/tips",
        indexes=index,
        columns=rr.Points3D.columns(positions=tips).partition([3] * len(joint_positions)),
    )


def _costs(result: dict[str, Any], trajectory: dict[str, NDArray[Any]]) -> NDArray[np.float64]:
    """The task's per-step cost of the 1 kHz true poses (the score's terms)."""
    from bt_manip.task import goals as task

    level = result.get("difficulty")
    goal = task.Pose(
        position=np.asarray(result["goal"]["position"], dtype=float),
        orientation=np.asarray(result["goal"]["orientation"], dtype=float),
    )
    positions, orientations = trajectory["object_position"], trajectory["object_orientation"]
    return np.array(
        [
            task.evaluate(goal, task.Pose(position=p, orientation=q), level)
            for p, q in zip(positions, orientations, strict=True)
        ]
    )


def save_recording(
    run_dir: str | os.PathLike[str],
    rrd_path: str | os.PathLike[str],
    rate_hz: float = DEFAULT_RATE_HZ,
) -> dict[str, Any]:
    """Build the recording of ``run_dir`` and write it to ``rrd_path`` (with its layout).

    Returns:
        :func:`log_episode`'s summary plus ``path`` and ``bytes`` (file size).

    Raises:
        ValueError: rerun-sdk missing (the install hint), or a malformed run directory.
    """
    import_rerun()
    read_run(run_dir)  # fail on a bad directory before creating the file
    path = Path(rrd_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = new_recording(run_dir)
    rec.save(path, default_blueprint=blueprint())
    try:
        summary = log_episode(rec, run_dir, rate_hz)
    finally:
        rec.flush()
        rec.disconnect()
    summary.update({"path": str(path), "bytes": path.stat().st_size})
    return summary


def new_recording(run_dir: str | os.PathLike[str]) -> Any:
    """A fresh :class:`rerun.RecordingStream` named after the run directory."""
    rr = import_rerun()
    rec = rr.RecordingStream(application_id="bt_manip", recording_id=None)
    rec.send_recording_name(Path(run_dir).resolve().name)
    return rec


def rrd_entities(rrd_path: str | os.PathLike[str]) -> dict[str, tuple[float, float] | None]:
    """Entity paths of an ``.rrd`` with the ``sim_time`` range [s] each covers (``None``:
    static only) -- the read-back the tests and ``bt-manip view --check`` use."""
    rr = import_rerun()
    spans: dict[str, tuple[float, float] | None] = {}
    for chunk in rr.chunk.RrdReader(rrd_path).stream().to_chunks():
        path = chunk.entity_path
        spans.setdefault(path, None)
        if TIMELINE not in chunk.timeline_names:
            continue
        column = chunk.to_record_batch().column(TIMELINE)
        values = np.asarray(column.cast("int64").to_numpy(zero_copy_only=False), dtype=float)
        if not len(values):
            continue
        low, high = values.min() * 1e-9, values.max() * 1e-9
        old = spans[path]
        spans[path] = (low, high) if old is None else (min(old[0], low), max(old[1], high))
    return spans
