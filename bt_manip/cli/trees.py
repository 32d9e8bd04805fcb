"""``bt-manip show``, ``validate`` and ``trees``: looking at trees without running them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bt_manip.cli import plugin_options
from bt_manip.framework.errors import BtManipError

PROG = "bt-manip"


def cmd_show(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip show TREE``."""
    from bt_manip.framework.build import build
    from bt_manip.framework.display import render
    from bt_manip.framework.tree_catalogue import load_tree

    spec = load_tree(args.tree, plugin_options.trees_from_args(args))
    built = build(spec, plugin_options.registry_from_args(args))
    text = render(built, args.format, blackboard=args.blackboard)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        print(f"wrote {args.output}")
    else:
        print(text)
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip validate TREE...``: every problem of every tree, exit 1 if any."""
    from bt_manip.framework.tree_catalogue import read_tree
    from bt_manip.framework.validation import validate

    registry = plugin_options.registry_from_args(args)
    trees = plugin_options.trees_from_args(args)
    failed = 0
    for name in args.trees:
        try:
            spec, issues = read_tree(name, trees)
        except BtManipError as exc:  # no such file or name, a broken or conflicting plugin tree
            print(f"{exc}")
            failed += 1
            continue
        if spec is not None and spec.main in spec.trees:
            issues = issues + validate(spec, registry)
        if issues or spec is None:
            failed += 1
            for issue in issues:
                print(issue)
                if args.debug and issue.detail:
                    print(issue.detail, end="" if issue.detail.endswith("\n") else "\n")
        else:
            print(f"{name}: ok ({spec.main}, {len(spec.trees)} tree(s))")
    if len(args.trees) > 1 or failed:
        print(f"{len(args.trees) - failed} of {len(args.trees)} valid", file=sys.stderr)
    return 1 if failed else 0


def cmd_trees(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip trees``: name, distribution, source and description of each named
    tree; exit 1 when one does not load or a name conflicts."""
    catalogue = plugin_options.trees_from_args(args)
    conflicts = catalogue.conflicts()
    rows, errors = [], []
    for entry in catalogue.entries():
        if entry.name in conflicts:
            rows.append((entry.name, entry.distribution, entry.source, "CONFLICT"))
            continue
        try:
            description = " ".join(entry.load().description.split())
        except BtManipError as exc:
            errors.append(exc)
            description = "BROKEN"
        rows.append((entry.name, entry.distribution, entry.source, description))
    for name in conflicts:
        try:
            catalogue.entry(name)
        except BtManipError as exc:
            errors.append(exc)
    widths = [max([len(r[i]) for r in rows] + [4]) for i in range(3)]
    for name, dist, source, description in rows:
        print(f"{name:<{widths[0]}}  {dist:<{widths[1]}}  {source:<{widths[2]}}  {description}")
    for exc in errors:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return 1 if errors else 0


def register(subparsers: Any) -> None:
    """Add ``show``, ``validate`` and ``trees`` to ``subparsers`` (from ``add_subparsers``)."""
    show = subparsers.add_parser("show", help="show a tree as unicode, dot or svg")
    show.add_argument("tree", help="tree file or tree name")
    show.add_argument("--format", choices=("unicode", "dot", "svg"), default="unicode")
    show.add_argument("--blackboard", action="store_true", help="dot/svg: add blackboard keys")
    show.add_argument("--output", "-o", help="write to this file instead of stdout")
    show.set_defaults(func=cmd_show)

    validate = subparsers.add_parser(
        "validate", help="check tree files or named trees; exit 1 if any is invalid"
    )
    validate.add_argument("trees", nargs="+", metavar="TREE")
    validate.set_defaults(func=cmd_validate)

    trees = subparsers.add_parser(
        "trees", help="list the named trees (stock and plugins') with their sources"
    )
    trees.set_defaults(func=cmd_trees)
