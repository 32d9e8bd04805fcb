"""``bt-manip``: run and evaluate episodes, list and describe primitives, show and validate trees.

This module is the one entry point: it assembles the parser and prints errors. Each command
group lives in its own module and adds itself with ``register(subparsers)``:
:mod:`~bt_manip.cli.run` (``run``), :mod:`~bt_manip.cli.check` (``check``),
:mod:`~bt_manip.cli.primitives` (``primitives``, ``describe``), :mod:`~bt_manip.cli.trees`
(``show``, ``validate``, ``trees``), :mod:`~bt_manip.cli.evaluation` (``eval``, ``plot``),
:mod:`~bt_manip.cli.view` (``view``).

Exit codes: 0 success; 1 a problem with the input (invalid tree, unknown primitive, broken plugin,
bad goal file) or a node that raised during ``run``; 2 bad command-line usage (argparse).
Errors print as ``bt-manip: error: <place>: <what>`` on stderr, without a traceback unless
``--debug`` is given. See ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from bt_manip.cli import check, evaluation, plugin_options, primitives, run, trees, view
from bt_manip.cli.banners import import_simulator_quietly
from bt_manip.framework.errors import BtManipError, ValidationError

PROG = "bt-manip"
COMMAND_GROUPS = (run, check, primitives, trees, evaluation, view)
"""The modules whose ``register(subparsers)`` add the commands, in ``--help`` order."""


def make_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for docs and tests)."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    plugin_options.add_arguments(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in COMMAND_GROUPS:
        group.register(sub)
    return parser


def print_error(exc: BaseException) -> None:
    """One line per problem on stderr: ``bt-manip: error: <place>: <what>``."""
    if isinstance(exc, ValidationError) and exc.issues:
        for issue in exc.issues:
            print(f"{PROG}: error: {issue}", file=sys.stderr)
        return
    message = " ".join(str(exc).split()) or type(exc).__name__
    print(f"{PROG}: error: {message}", file=sys.stderr)


def _print_issue_details(exc: BaseException) -> None:
    """With ``--debug``: what the one-line issues leave out (a broken plugin's traceback)."""
    for issue in getattr(exc, "issues", ()):
        if issue.detail:
            print(f"{issue}\n{issue.detail}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bt-manip`` console script."""
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        if not args.debug:
            import_simulator_quietly()
        return int(args.func(args))
    except (BtManipError, ValueError, TypeError, LookupError, OSError, ImportError) as exc:
        if args.debug:
            _print_issue_details(exc)
            raise
        print_error(exc)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
