"""``bt-manip check RUN_DIR``: a run's torques and joints against the robot's limits."""

from __future__ import annotations

import argparse
import sys
from typing import Any

PROG = "bt-manip"


def cmd_check(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip check``: exit 0 when every limit holds, 1 otherwise."""
    from bt_manip.episodes.check import check_run

    report = check_run(args.run_dir)
    print("\n".join(report.lines()))
    if not report.ok:
        failed = ", ".join(c.name for c in report.checks if c.ok is False)
        print(f"{PROG}: error: {report.path}: limits not respected: {failed}", file=sys.stderr)
    return 0 if report.ok else 1


def register(subparsers: Any) -> None:
    """Add ``check`` to ``subparsers`` (from ``add_subparsers``)."""
    check = subparsers.add_parser(
        "check", help="check a run's trajectory.npz against the torque and joint limits"
    )
    check.add_argument("run_dir", metavar="RUN_DIR", help="directory written by `bt-manip run`")
    check.set_defaults(func=cmd_check)
