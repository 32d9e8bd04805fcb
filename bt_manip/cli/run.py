"""``bt-manip run``: one episode, with its episode and fault-injection options.

See ``docs/cli.md``; the handler raises ``ValueError`` for bad input (one line, exit 1 through
:func:`bt_manip.cli.main.main`) before any simulator is built or any directory created.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bt_manip.cli import fault_options, plugin_options
from bt_manip.framework.errors import ValidationError

PROG = "bt-manip"


def _check_episode_options(args: argparse.Namespace) -> None:
    if args.level is None and args.goal is None:
        raise ValueError("--level is required unless --goal gives the difficulty")
    if args.level is not None and args.level not in (1, 2, 3, 4):
        raise ValueError(f"--level must be 1, 2, 3 or 4, got {args.level}")
    if not args.duration > 0 or args.duration == float("inf"):
        raise ValueError(f"--duration must be a finite number of seconds > 0, got {args.duration}")


def cmd_run(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip run``."""
    from bt_manip.episodes import run_dir
    from bt_manip.episodes.episode import (
        default_out_dir,
        read_goal,
        read_initial_pose,
        run_episode,
        write_outputs,
    )
    from bt_manip.framework.tree_catalogue import load_tree
    from bt_manip.framework.validation import validate

    _check_episode_options(args)
    realtime_config = None
    if args.realtime or args.platform == "robot":
        from bt_manip.sim.realtime import RealTimeConfig

        realtime_config = RealTimeConfig(max_action_repetitions=args.max_repetitions)
    if args.platform == "robot" and args.goal is None:
        raise ValueError("--platform robot reads the goal from an RRC goal.json: give --goal FILE")
    level = args.level
    # Check every input before building a simulation or creating any directory.
    if args.goal is not None:
        level = read_goal(args.goal).level
        if args.level is not None and args.level != level:
            raise ValueError(
                f"--level {args.level} contradicts {args.goal}, whose difficulty is {level}"
            )
    if args.init is not None:
        read_initial_pose(args.init)
    if args.rerun is not None:
        from bt_manip.episodes.recording import import_rerun

        if not str(args.rerun).endswith(".rrd"):
            raise ValueError(f"--rerun {args.rerun}: the recording file must end in .rrd")
        import_rerun()  # a missing rerun-sdk is reported before the episode runs
    faults = fault_options.from_args(args)
    latest_drop = None if faults is None else faults.latest_drop_s
    if latest_drop is not None and latest_drop >= args.duration:
        raise ValueError(
            f"--drop-at {args.drop_at} must be before the end of the episode "
            f"(--duration {args.duration:g} s)"
        )
    registry = plugin_options.registry_from_args(args)
    trees = plugin_options.trees_from_args(args)
    tree = args.tree if args.tree is not None else f"level{level}"
    issues = validate(load_tree(tree, trees), registry)
    if issues:
        raise ValidationError(issues)
    out = Path(args.out) if args.out else default_out_dir(level, args.seed)
    if run_dir.is_run_dir(out) and not args.overwrite:
        raise ValueError(
            f"--out {out} already holds {run_dir.RESULT_FILE}; choose another directory or pass "
            "--overwrite"
        )
    out.mkdir(parents=True, exist_ok=True)
    events_path = out / run_dir.EVENTS_FILE
    telemetry = None
    if args.rerun is not None:
        from bt_manip.episodes.telemetry import Telemetry

        telemetry = Telemetry()
    result = run_episode(
        level=args.level,
        goal_file=args.goal,
        init_file=args.init,
        seed=args.seed,
        duration_s=args.duration,
        tree=tree,
        registry=registry,
        trees=trees,
        visualization=args.gui,
        tick_rate_hz=args.tick_rate,
        events_path=events_path,
        echo=sys.stderr if args.verbose else None,
        live=sys.stderr if args.live else None,
        faults=faults,
        video_path=args.video,
        video_fps=args.video_fps,
        realtime=args.realtime,
        realtime_config=realtime_config,
        realtime_backend=args.realtime_backend,
        realtime_planning=args.realtime_planning,
        realtime_action_lead_steps=args.action_lead,
        platform=args.platform,
        telemetry=telemetry,
    )
    result_path, trajectory_path = write_outputs(result, out, telemetry=telemetry)
    print(
        f"level {result.metadata['difficulty']} seed {args.seed}: score {result.score:.1f} over "
        f"{result.steps} steps, final cost {result.final_cost:.4f}, tree {result.tree_status}"
    )
    print(f"wrote {result_path}, {trajectory_path} and {events_path}")
    if args.video:
        print(f"wrote {args.video}")
    if args.rerun is not None:
        from bt_manip.episodes.recording import save_recording

        saved = save_recording(out, args.rerun)
        print(
            f"wrote {out / 'telemetry.npz'} and {saved['path']} ({saved['bytes'] / 1e6:.1f} MB, "
            f"{saved['samples']} samples to t = {saved['end_s']:g} s; open it with "
            f"`rerun {saved['path']}` or `bt-manip view {out}`)"
        )
    if result.error is not None:
        print(f"{PROG}: error: {' '.join(result.error.message.split())}", file=sys.stderr)
        if args.debug and result.error.traceback:
            print(result.error.traceback, file=sys.stderr)
        return 1
    return 0


def register(subparsers: Any) -> None:
    """Add ``run`` to ``subparsers`` (from ``add_subparsers``)."""
    from bt_manip.control.loop import ACTION_LEAD_STEPS, MAX_ACTION_LEAD_STEPS

    run = subparsers.add_parser(
        "run", help="run one episode and write result.json + trajectory.npz"
    )
    run.add_argument("--level", type=int, help="task level 1-4 (default: the goal file's)")
    run.add_argument("--goal", help="RRC goal.json (its difficulty is the level)")
    run.add_argument("--init", help="initial object pose JSON {position, orientation}")
    run.add_argument("--seed", type=int, default=0, help="seed for goal, pose, noise (default 0)")
    run.add_argument(
        "--duration",
        type=float,
        default=120.0,
        help="episode length in seconds of simulation time (default 120)",
    )
    run.add_argument(
        "--tree", help="tree file or tree name, see `bt-manip trees` (default level<N>)"
    )
    run.add_argument("--out", help="output directory (default runs/level<N>-seed<S>-<time>)")
    run.add_argument("--overwrite", action="store_true", help="allow replacing results in --out")
    run.add_argument("--gui", action="store_true", help="open the pybullet GUI")
    run.add_argument(
        "--tick-rate",
        type=float,
        default=250.0,
        help="tree tick rate in Hz (default 250; must divide 1000)",
    )
    run.add_argument("--live", action="store_true", help="print the tree with statuses as it runs")
    run.add_argument("--verbose", "-v", action="store_true", help="print status events")
    run.add_argument("--video", metavar="PATH", help="record a video of the episode (e.g. a .gif)")
    run.add_argument(
        "--video-fps",
        type=float,
        default=12.0,
        help="video frames per second of simulation time (default 12; ~70 ms wall per frame)",
    )
    run.add_argument(
        "--realtime",
        action="store_true",
        help="real-time mode: the simulator steps at 1 kHz on the wall clock, the control loop "
        "runs on its own thread beside the tree (docs/realtime.md)",
    )
    run.add_argument(
        "--realtime-backend",
        choices=("process", "thread"),
        default="process",
        help="real-time mode: the simulator's backend in a child process (default, as "
        "robot_interfaces' multi-process backend) or a thread of this process",
    )
    run.add_argument(
        "--realtime-planning",
        choices=("process", "inline"),
        default="process",
        help="real-time mode: grasp searches in a planning process beside the tree (default) or "
        "in the tree's ticks, as in stepped mode",
    )
    run.add_argument(
        "--max-repetitions",
        type=_non_negative_int,
        default=100,
        metavar="N",
        help="real-time mode: stop after N consecutive repeated (late) actions (default 100)",
    )
    run.add_argument(
        "--action-lead",
        type=_action_lead,
        default=None,
        metavar="N",
        help="real-time mode: apply the action computed from observation t at step t + N, N - 1 "
        f"actions queued ahead (default {ACTION_LEAD_STEPS}; 1 to {MAX_ACTION_LEAD_STEPS}; "
        "docs/realtime.md)",
    )
    run.add_argument(
        "--platform",
        choices=("sim", "robot"),
        default="sim",
        help="'robot' drives robot_fingers' TriFingerPlatformWithObjectFrontend in real-time "
        "mode (needs --goal; docs/platform.md, running on the robot)",
    )
    run.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="record the episode for the Rerun viewer (needs the viz extra; also writes "
        "telemetry.npz; see docs/visualisation.md)",
    )
    fault_options.add_arguments(run)
    run.set_defaults(func=cmd_run)


def _action_lead(text: str) -> int:
    """argparse type: a ``ControlLoop.action_lead_steps`` (1 to ``MAX_ACTION_LEAD_STEPS``)."""
    from bt_manip.control.loop import MAX_ACTION_LEAD_STEPS, checked_action_lead

    try:
        return checked_action_lead(int(text), "the action lead")
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an integer from 1 to {MAX_ACTION_LEAD_STEPS}, got {text!r}"
        ) from None


def _non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value
