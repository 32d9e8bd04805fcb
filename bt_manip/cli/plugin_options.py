"""The plugin-choice options of ``bt-manip``: which distributions are read, who wins a name.

Global options (before the command), each repeatable::

    bt-manip --prefer Nudge=acme-prims validate my_tree.yaml   # acme-prims' Nudge wins
    bt-manip --plugin-deny other-prims primitives             # other-prims is not read at all
    BT_MANIP_DISABLE_PLUGIN_AUTOLOAD=1 bt-manip --plugin-allow bt-manip-wiggle trees

They apply to primitives (``bt_manip.primitives``) and named trees (``bt_manip.trees``) alike;
see :mod:`bt_manip.framework.plugin_selection`.
"""

from __future__ import annotations

import argparse

from bt_manip.framework.plugin_selection import PluginSelection
from bt_manip.framework.registry import Registry, default_registry
from bt_manip.framework.tree_catalogue import TreeCatalogue, default_catalogue


def parse_preference(text: str) -> tuple[str, str]:
    """``"Wiggle=bt-manip-wiggle"`` -> ``("Wiggle", "bt-manip-wiggle")``.

    Raises:
        ValueError: not ``NAME=DIST`` with both parts non-empty.
    """
    name, sep, dist = str(text).partition("=")
    if not sep or not name.strip() or not dist.strip():
        raise ValueError(f"--prefer must be NAME=DISTRIBUTION, e.g. Grasp=bt-manip, got {text!r}")
    return name.strip(), dist.strip()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--plugin-allow``, ``--plugin-deny`` and ``--prefer`` to the top-level parser."""
    group = parser.add_argument_group("plugins (docs/cli.md)")
    group.add_argument(
        "--plugin-allow",
        action="append",
        default=[],
        metavar="DIST",
        help="read this distribution's plugins even when BT_MANIP_DISABLE_PLUGIN_AUTOLOAD is set",
    )
    group.add_argument(
        "--plugin-deny",
        action="append",
        default=[],
        metavar="DIST",
        help="do not read this distribution's primitives and trees",
    )
    group.add_argument(
        "--prefer",
        action="append",
        default=[],
        metavar="NAME=DIST",
        help="when several distributions provide primitive or tree NAME, use DIST's",
    )


def selection_from_args(args: argparse.Namespace) -> PluginSelection | None:
    """The :class:`PluginSelection` of the parsed options (``None``: none given).

    Raises:
        ValueError: a ``--prefer`` that is not ``NAME=DIST``, or two for one name.
    """
    allow = getattr(args, "plugin_allow", None) or []
    deny = getattr(args, "plugin_deny", None) or []
    preferences = [parse_preference(text) for text in getattr(args, "prefer", None) or []]
    if not (allow or deny or preferences):
        return None
    prefer: dict[str, str] = {}
    for name, dist in preferences:
        if name in prefer and prefer[name] != dist:
            raise ValueError(
                f"--prefer names two distributions for {name!r}: {prefer[name]}, {dist}"
            )
        prefer[name] = dist
    return PluginSelection(allow=tuple(allow), deny=tuple(deny), prefer=prefer)


def registry_from_args(args: argparse.Namespace) -> Registry:
    """The primitive registry the options choose (the process-wide one when none is given)."""
    selection = selection_from_args(args)
    if selection is None:
        return default_registry()
    return Registry.from_entry_points(selection=selection)


def trees_from_args(args: argparse.Namespace) -> TreeCatalogue:
    """The named-tree catalogue the options choose (the process-wide one when none is given)."""
    selection = selection_from_args(args)
    if selection is None:
        return default_catalogue()
    return TreeCatalogue.from_entry_points(selection=selection)
