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

from bt_manip.errors import BtManipError, ValidationError

PROG = "bt-manip"


def _registry():
    from bt_manip.registry import default_registry

    return default_registry()


def _cmd_run(args: argparse.Namespace) -> int:
    from bt_manip.episode import default_out_dir, resolve_tree, run_episode, write_outputs
    from bt_manip.spec_yaml import load
    from bt_manip.validation import validate

    if args.level is None and args.goal is None:
        raise ValueError("--level is required unless --goal gives the difficulty")
    if args.level is not None and args.level not in (1, 2, 3, 4):
        raise ValueError(f"--level must be 1, 2, 3 or 4, got {args.level}")
    level = args.level
    if args.goal is not None:
        from bt_manip.task import read_goal_file

        level = read_goal_file(args.goal).level
        if args.level is not None and args.level != level:
            raise ValueError(
                f"--level {args.level} contradicts {args.goal}, whose difficulty is {level}"
            )
    # Validate the tree before building a simulation or creating any directory.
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
    )
    result_path, trajectory_path = write_outputs(result, out)
    print(
        f"level {result.metadata['difficulty']} seed {args.seed}: score {result.score:.1f} over "
        f"{result.steps} steps, final cost {result.final_cost:.4f}, tree {result.tree_status}"
    )
    print(f"wrote {result_path}, {trajectory_path} and {events_path}")
    if result.error is not None:
        print(f"{PROG}: error: {result.error.message}", file=sys.stderr)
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
    from bt_manip.spec import BUILTINS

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
    from bt_manip.build import build
    from bt_manip.display import render
    from bt_manip.episode import resolve_tree
    from bt_manip.spec_yaml import load

    built = build(load(resolve_tree(args.tree)), _registry())
    text = render(built, args.format, blackboard=args.blackboard)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        print(f"wrote {args.output}")
    else:
        print(text)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from bt_manip.episode import resolve_tree
    from bt_manip.errors import TreeFileError
    from bt_manip.validation import validate_file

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


def _cmd_trees(args: argparse.Namespace) -> int:
    from bt_manip.episode import load_tree, stock_tree_names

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
    run.set_defaults(func=_cmd_run)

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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bt-manip`` console script."""
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (BtManipError, ValueError, TypeError, LookupError, OSError) as exc:
        if args.debug:
            raise
        message = str(exc).strip() or type(exc).__name__
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
