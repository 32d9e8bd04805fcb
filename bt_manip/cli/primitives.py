"""``bt-manip primitives`` and ``bt-manip describe``: what the installed plugins provide."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from bt_manip.cli import plugin_options
from bt_manip.framework.errors import BtManipError, PluginLoadError

PROG = "bt-manip"


def cmd_primitives(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip primitives``: exit 1 when a plugin is broken or a name conflicts."""
    registry = plugin_options.registry_from_args(args)
    conflicts = registry.conflicts()
    rows, errors = [], []
    for entry in registry.entries():
        if entry.name in conflicts:
            rows.append((entry.name, "CONFLICT", entry.distribution, entry.target))
            continue
        try:
            manifest = registry.manifest(entry.name)
            rows.append((entry.name, manifest.kind, entry.distribution, manifest.summary))
        except BtManipError as exc:
            errors.append(exc)
            rows.append((entry.name, "BROKEN", entry.distribution, str(exc)))
    for name in conflicts:
        try:
            registry.entry(name)
        except BtManipError as exc:
            errors.append(exc)
    if args.json:
        keys = ("name", "kind", "distribution", "summary")
        print(json.dumps([dict(zip(keys, r, strict=True)) for r in rows], indent=2))
    else:
        widths = [max([len(r[i]) for r in rows] + [4]) for i in range(3)]
        for name, kind, dist, summary in rows:
            print(f"{name:<{widths[0]}}  {kind:<{widths[1]}}  {dist:<{widths[2]}}  {summary}")
    for exc in errors:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        if args.debug and isinstance(exc, PluginLoadError) and exc.traceback_text:
            print(exc.traceback_text, file=sys.stderr, end="")
    return 1 if errors else 0


def cmd_describe(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip describe NAME``: a manifest, or a built-in's parameters."""
    from bt_manip.framework.spec import BUILTINS

    registry = plugin_options.registry_from_args(args)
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


def register(subparsers: Any) -> None:
    """Add ``primitives`` and ``describe`` to ``subparsers`` (from ``add_subparsers``)."""
    prims = subparsers.add_parser("primitives", help="list registered primitives and conditions")
    prims.add_argument("--json", action="store_true")
    prims.set_defaults(func=cmd_primitives)

    describe = subparsers.add_parser(
        "describe", help="print a primitive's (or built-in's) manifest"
    )
    describe.add_argument("name")
    describe.add_argument("--json", action="store_true")
    describe.set_defaults(func=cmd_describe)
