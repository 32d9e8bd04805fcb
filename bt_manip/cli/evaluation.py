"""``bt-manip eval`` and ``bt-manip plot``: the evaluation and picture subcommands.

:func:`register` adds both to the ``bt-manip`` parser (``bt_manip.cli.main.make_parser``)::

    bt-manip eval --levels 1,2,3,4 --episodes 20 --seed 7 --out evals/run1
    bt-manip eval ... --backend ray --ray-address auto     # on an existing Ray cluster
    bt-manip plot evals/run1                # score distribution per level -> evals/run1/scores.png
    bt-manip plot evals/run1/level4/episode000-seed123     # errors against time -> errors.png

Handlers raise ``ValueError`` for bad input; :func:`bt_manip.cli.main.main` turns that into one
line on stderr and exit status 1. ``eval`` exits 1 also when an episode could not run (rerun the
same command to retry the missing ones).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bt_manip.cli import fault_options, plugin_options

if TYPE_CHECKING:
    from bt_manip.episodes.summary import Summary


def parse_levels(text: str) -> list[int]:
    """``"1,2,4"`` -> ``[1, 2, 4]``; raises ValueError naming ``--levels`` otherwise."""
    try:
        levels = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ValueError(
            f"--levels must be comma-separated level numbers like 1,2,3,4, got {text!r}"
        ) from None
    if not levels:
        raise ValueError("--levels must name at least one level")
    bad = [level for level in levels if level not in (1, 2, 3, 4)]
    if bad:
        raise ValueError(f"--levels must be among 1, 2, 3, 4, got {bad[0]}")
    if len(set(levels)) != len(levels):
        raise ValueError(f"--levels must not repeat a level, got {text!r}")
    return levels


def _positive_int(name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")


def cmd_eval(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip eval``."""
    levels = parse_levels(args.levels)
    _positive_int("--episodes", args.episodes)
    _positive_int("--workers", args.workers)
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if not args.duration > 0:
        raise ValueError(f"--duration must be > 0 seconds, got {args.duration}")
    if args.ray_address is not None and args.backend != "ray":
        raise ValueError("--ray-address needs --backend ray")
    if plugin_options.selection_from_args(args) is not None:
        raise ValueError(
            "eval does not take --plugin-allow, --plugin-deny or --prefer: its worker processes "
            "read the installed plugins (uninstall the one you do not want, or set "
            "BT_MANIP_DISABLE_PLUGIN_AUTOLOAD)"
        )
    if args.rerun:
        from bt_manip.episodes.recording import import_rerun

        import_rerun()  # a missing rerun-sdk is reported before any episode runs
    if threading.current_thread() is not threading.main_thread():  # signals need the main one
        summary = _evaluate(args, levels)
    else:
        previous = signal.signal(signal.SIGTERM, _exit_on_sigterm)
        try:
            summary = _evaluate(args, levels)
        finally:
            signal.signal(signal.SIGTERM, previous)
    print(summary.table())
    print(
        f"ran {summary.ran}, skipped {summary.skipped} already finished; "
        f"wrote {Path(args.out) / 'summary.json'}"
    )
    for failure in summary.failed:
        print(
            f"bt-manip: error: level {failure['level']} episode {failure['index']} "
            f"(seed {failure['seed']}) did not run: {failure['error']}",
            file=sys.stderr,
        )
    return 0 if summary.complete else 1


def _exit_on_sigterm(signum: int, frame: object) -> None:
    """SIGTERM during an evaluation: exit through the normal clean-up (the pool's workers are
    stopped and the summary of the finished episodes is kept), as Ctrl-C does."""
    raise SystemExit(128 + signum)


def _evaluate(args: argparse.Namespace, levels: list[int]) -> Summary:
    """``evaluate`` with the command line's settings."""
    from bt_manip.episodes.evaluation import evaluate

    return evaluate(
        levels=levels,
        episodes=args.episodes,
        seed=args.seed,
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        duration_s=args.duration,
        tree=args.tree,
        out_dir=args.out,
        progress=not args.quiet,
        faults=fault_options.from_args(args),
        rerun=args.rerun,
    )


def cmd_plot(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip plot``: an episode directory or an evaluation directory."""
    from bt_manip.episodes import plotting, run_dir

    directory = Path(args.dir)
    if not directory.is_dir():
        raise ValueError(f"{directory}: no such directory")
    if run_dir.is_run_dir(directory):
        out = plotting.plot_run(directory, args.out)
    elif run_dir.is_eval_dir(directory):
        out = plotting.plot_eval(directory, args.out)
    else:
        raise ValueError(
            f"{directory}: neither a run directory ({run_dir.RESULT_FILE}) nor an evaluation "
            f"directory ({run_dir.SUMMARY_FILE})"
        )
    print(f"wrote {out}")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``eval`` and ``plot`` subcommands to ``subparsers`` (from ``add_subparsers``)."""
    ev = subparsers.add_parser(
        "eval",
        help="run many episodes per level in parallel; resumable; writes summary.json",
        description="Run --episodes episodes of each level (seeds derived from --seed), in "
        "parallel, skipping episodes already finished in --out.",
    )
    ev.add_argument("--levels", default="1,2,3,4", help="comma-separated levels (default 1,2,3,4)")
    ev.add_argument("--episodes", type=int, required=True, help="episodes per level")
    ev.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    ev.add_argument(
        "--workers", type=int, help="parallel episodes (default: the number of CPU cores)"
    )
    ev.add_argument(
        "--backend", choices=("local", "ray"), default="local", help="default local processes"
    )
    ev.add_argument("--ray-address", help="address of an existing Ray cluster (e.g. auto)")
    ev.add_argument(
        "--duration",
        type=float,
        default=120.0,
        help="episode length in seconds of simulation time (default 120)",
    )
    ev.add_argument(
        "--tree", help="tree file or stock tree name for every level (default level<N>)"
    )
    ev.add_argument("--out", required=True, help="evaluation directory (reuse it to resume)")
    ev.add_argument("--quiet", "-q", action="store_true", help="no progress line")
    ev.add_argument(
        "--rerun",
        action="store_true",
        help="also record each episode for Rerun: episode.rrd and telemetry.npz in its directory",
    )
    fault_options.add_arguments(ev)
    ev.set_defaults(func=cmd_eval)

    plot = subparsers.add_parser(
        "plot",
        help="PNG of an episode's errors against time, or of an evaluation's scores",
    )
    plot.add_argument("dir", metavar="RUN_DIR|EVAL_DIR")
    plot.add_argument("--out", help="PNG path (default RUN_DIR/errors.png or EVAL_DIR/scores.png)")
    plot.set_defaults(func=cmd_plot)
