"""``bt-manip``: run episodes, list and describe primitives, show and validate trees.

Exit codes: 0 success; 1 a problem with the input (invalid tree, unknown primitive, broken plugin,
bad goal file) or a node that raised during ``run``; 2 bad command-line usage (argparse).
Errors print as ``bt-manip: error: <place>: <what>`` on stderr, without a traceback unless
``--debug`` is given. See ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from bt_manip.framework.errors import BtManipError, ValidationError

PROG = "bt-manip"


def _registry():
    from bt_manip.framework.registry import default_registry

    return default_registry()


def _cmd_run(args: argparse.Namespace) -> int:
    from bt_manip.episodes.episode import (
        default_out_dir,
        read_goal,
        read_initial_pose,
        resolve_tree,
        run_episode,
        write_outputs,
    )
    from bt_manip.framework.spec_yaml import load
    from bt_manip.framework.validation import validate
    from bt_manip.sim import faults as fault_options

    if args.level is None and args.goal is None:
        raise ValueError("--level is required unless --goal gives the difficulty")
    if args.level is not None and args.level not in (1, 2, 3, 4):
        raise ValueError(f"--level must be 1, 2, 3 or 4, got {args.level}")
    if not args.duration > 0 or args.duration == float("inf"):
        raise ValueError(f"--duration must be a finite number of seconds > 0, got {args.duration}")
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
    faults = fault_options.from_args(args)
    latest_drop = None if faults is None else faults.latest_drop_s
    if latest_drop is not None and latest_drop >= args.duration:
        raise ValueError(
            f"--drop-at {args.drop_at} must be before the end of the episode "
            f"(--duration {args.duration:g} s)"
        )
    tree_path = resolve_tree(args.tree if args.tree is not None else f"level{level}")
    issues = validate(load(tree_path), _registry())
    if issues:
        raise ValidationError(issues)
    out = Path(args.out) if args.out else default_out_dir(level, args.seed)
    if (out / "result.json").exists() and not args.overwrite:
        raise ValueError(
            f"--out {out} already holds result.json; choose another directory or pass --overwrite"
        )
    out.mkdir(parents=True, exist_ok=True)
    events_path = out / "events.jsonl"
    result = run_episode(
        level=args.level,
        goal_file=args.goal,
        init_file=args.init,
        seed=args.seed,
        duration_s=args.duration,
        tree=args.tree,
        visualization=args.gui,
        tick_rate_hz=args.tick_rate,
        events_path=events_path,
        echo=sys.stderr if args.verbose else None,
        live=sys.stderr if args.live else None,
        faults=faults,
        video_path=args.video,
        video_fps=args.video_fps,
    )
    result_path, trajectory_path = write_outputs(result, out)
    print(
        f"level {result.metadata['difficulty']} seed {args.seed}: score {result.score:.1f} over "
        f"{result.steps} steps, final cost {result.final_cost:.4f}, tree {result.tree_status}"
    )
    print(f"wrote {result_path}, {trajectory_path} and {events_path}")
    if args.video:
        print(f"wrote {args.video}")
    if result.error is not None:
        print(f"{PROG}: error: {' '.join(result.error.message.split())}", file=sys.stderr)
        if args.debug and result.error.traceback:
            print(result.error.traceback, file=sys.stderr)
        return 1
    return 0


def _cmd_primitives(args: argparse.Namespace) -> int:
    registry = _registry()
    rows, errors = [], []
    for entry in registry.entries():
        try:
            manifest = registry.manifest(entry.name)
            rows.append((entry.name, manifest.kind, entry.distribution, manifest.summary))
        except BtManipError as exc:
            errors.append(exc)
            rows.append((entry.name, "BROKEN", entry.distribution, str(exc)))
    if args.json:
        print(
            json.dumps(
                [
                    dict(zip(("name", "kind", "distribution", "summary"), r, strict=True))
                    for r in rows
                ],
                indent=2,
            )
        )
    else:
        widths = [max([len(r[i]) for r in rows] + [4]) for i in range(3)]
        for name, kind, dist, summary in rows:
            print(f"{name:<{widths[0]}}  {kind:<{widths[1]}}  {dist:<{widths[2]}}  {summary}")
    for exc in errors:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
    return 1 if errors else 0


def _cmd_describe(args: argparse.Namespace) -> int:
    from bt_manip.framework.spec import BUILTINS

    registry = _registry()
    builtin = BUILTINS.get(args.name)
    if builtin is not None and args.name not in registry:
        lines = [f"{builtin.name} (built-in {builtin.role})", f"  {builtin.summary}"]
        for p in builtin.params:
            default = "required" if p.required else f"default {p.default!r}"
            unit = f", {p.units}" if p.units else ""
            lines.append(f"    {p.name} ({p.type_name}, {default}{unit}): {p.summary}")
        print("\n".join(lines))
        return 0
    manifest = registry.manifest(args.name)
    entry = registry.entry(args.name)
    if args.json:
        data = manifest.to_dict()
        data["distribution"] = entry.distribution
        data["target"] = entry.target
        print(json.dumps(data, indent=2))
    else:
        print(manifest.describe())
        print(f"  provided by: {entry.distribution} ({entry.target})")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from bt_manip.episodes.episode import resolve_tree
    from bt_manip.framework.build import build
    from bt_manip.framework.display import render
    from bt_manip.framework.spec_yaml import load

    built = build(load(resolve_tree(args.tree)), _registry())
    text = render(built, args.format, blackboard=args.blackboard)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        print(f"wrote {args.output}")
    else:
        print(text)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from bt_manip.episodes.episode import resolve_tree
    from bt_manip.framework.errors import TreeFileError
    from bt_manip.framework.validation import validate_file

    registry = _registry()
    failed = 0
    for name in args.trees:
        try:
            spec, issues = validate_file(resolve_tree(name), registry)
        except TreeFileError as exc:
            print(f"{exc}")
            failed += 1
            continue
        if issues:
            failed += 1
            for issue in issues:
                print(issue)
        else:
            print(f"{name}: ok ({spec.main}, {len(spec.trees)} tree(s))")
    if len(args.trees) > 1 or failed:
        print(f"{len(args.trees) - failed} of {len(args.trees)} valid", file=sys.stderr)
    return 1 if failed else 0


def _cmd_check(args: argparse.Namespace) -> int:
    from bt_manip.episodes.check import check_run

    report = check_run(args.run_dir)
    print("\n".join(report.lines()))
    if not report.ok:
        failed = ", ".join(c.name for c in report.checks if c.ok is False)
        print(f"{PROG}: error: {report.path}: limits not respected: {failed}", file=sys.stderr)
    return 0 if report.ok else 1


def _cmd_trees(args: argparse.Namespace) -> int:
    from bt_manip.episodes.episode import load_tree, stock_tree_names

    for name in stock_tree_names():
        spec = load_tree(name)
        print(f"{name:<10} {spec.description}")
    return 0


def make_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for docs and tests)."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run one episode and write result.json + trajectory.npz")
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
    run.add_argument("--tree", help="tree file or stock tree name (default level<N>)")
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
    from bt_manip.sim import faults

    faults.add_arguments(run)
    run.set_defaults(func=_cmd_run)

    check = sub.add_parser(
        "check", help="check a run's trajectory.npz against the torque and joint limits"
    )
    check.add_argument("run_dir", metavar="RUN_DIR", help="directory written by `bt-manip run`")
    check.set_defaults(func=_cmd_check)

    prims = sub.add_parser("primitives", help="list registered primitives and conditions")
    prims.add_argument("--json", action="store_true")
    prims.set_defaults(func=_cmd_primitives)

    describe = sub.add_parser("describe", help="print a primitive's (or built-in's) manifest")
    describe.add_argument("name")
    describe.add_argument("--json", action="store_true")
    describe.set_defaults(func=_cmd_describe)

    show = sub.add_parser("show", help="show a tree as unicode, dot or svg")
    show.add_argument("tree", help="tree file or stock tree name")
    show.add_argument("--format", choices=("unicode", "dot", "svg"), default="unicode")
    show.add_argument("--blackboard", action="store_true", help="dot/svg: add blackboard keys")
    show.add_argument("--output", "-o", help="write to this file instead of stdout")
    show.set_defaults(func=_cmd_show)

    validate = sub.add_parser("validate", help="check tree files; exit 1 if any is invalid")
    validate.add_argument("trees", nargs="+", metavar="TREE")
    validate.set_defaults(func=_cmd_validate)

    trees = sub.add_parser("trees", help="list the stock trees")
    trees.set_defaults(func=_cmd_trees)

    from bt_manip.cli import evaluation as cli_eval

    cli_eval.register(sub)
    return parser


_BANNERS = (
    "pybullet build time:",
    "Gym has been unmaintained since 2022",
    "Please upgrade to Gymnasium,",
    "Users of this version of Gym should",
    "See the migration guide at https://gymnasium.farama.org/",
)
"""Starts of the lines pybullet (C, on file descriptor 2) and gym (via trifinger_simulation)
print on import; the CLI swallows exactly these so that an error stays one line."""


def import_simulator_quietly() -> None:
    """Import pybullet and trifinger_simulation without their import banners on stderr.

    Everything else they print is passed on to stderr. A failing import raises as usual (with
    its output passed on first). Idempotent: does nothing once they are imported.
    """
    if "trifinger_simulation" in sys.modules and "pybullet" in sys.modules:
        return
    import contextlib
    import io
    import os
    import tempfile

    python_err = io.StringIO()
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None  # stderr is not a real file (e.g. captured): only Python-level output
    with tempfile.TemporaryFile(mode="w+b") as native_err:
        saved = None
        if fd is not None:
            sys.stderr.flush()
            saved = os.dup(fd)
            os.dup2(native_err.fileno(), fd)
        try:
            with contextlib.redirect_stderr(python_err):
                import pybullet  # noqa: F401
                import trifinger_simulation  # noqa: F401
        finally:
            if saved is not None:
                os.dup2(saved, fd)
                os.close(saved)
            native_err.seek(0)
            text = native_err.read().decode("utf-8", "replace") + python_err.getvalue()
            kept = [line for line in text.splitlines() if line and not line.startswith(_BANNERS)]
            if kept:
                print("\n".join(kept), file=sys.stderr)


def _print_error(exc: BaseException) -> None:
    """One line per problem on stderr: ``bt-manip: error: <place>: <what>``."""
    if isinstance(exc, ValidationError) and exc.issues:
        for issue in exc.issues:
            print(f"{PROG}: error: {issue}", file=sys.stderr)
        return
    message = " ".join(str(exc).split()) or type(exc).__name__
    print(f"{PROG}: error: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bt-manip`` console script."""
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        if not args.debug:
            import_simulator_quietly()
        return int(args.func(args))
    except (BtManipError, ValueError, TypeError, LookupError, OSError) as exc:
        if args.debug:
            raise
        _print_error(exc)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
