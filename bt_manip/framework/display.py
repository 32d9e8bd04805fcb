"""Showing trees: unicode text (optionally with live statuses), Graphviz dot, and SVG.

All three go through py_trees' own renderers on a built tree (``bt_manip.framework.build.build``),
so what
you see is exactly what runs. SVG needs Graphviz's ``dot`` program on PATH; without it
:func:`render` raises :class:`~bt_manip.framework.errors.GraphvizNotFoundError` with the fix.
"""

from __future__ import annotations

import shutil

import py_trees

from bt_manip.framework.build import BuiltTree
from bt_manip.framework.errors import GraphvizNotFoundError

FORMATS = ("unicode", "dot", "svg")


def _root(tree: BuiltTree | py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
    return tree.root if isinstance(tree, BuiltTree) else tree


def unicode_text(tree: BuiltTree | py_trees.behaviour.Behaviour, show_status: bool = False) -> str:
    """The tree as unicode text; with ``show_status`` each node's last status is marked."""
    return py_trees.display.unicode_tree(_root(tree), show_status=show_status)


def dot_text(tree: BuiltTree | py_trees.behaviour.Behaviour, blackboard: bool = False) -> str:
    """The tree as Graphviz dot source; ``blackboard`` adds the blackboard keys and their flow."""
    graph = py_trees.display.dot_tree(_root(tree), with_blackboard_variables=blackboard)
    return graph.to_string()


def svg_text(tree: BuiltTree | py_trees.behaviour.Behaviour, blackboard: bool = False) -> str:
    """The tree as SVG.

    Raises:
        GraphvizNotFoundError: Graphviz's ``dot`` is not on PATH.
    """
    if shutil.which("dot") is None:
        raise GraphvizNotFoundError(
            "svg output needs Graphviz's 'dot' program, which is not on PATH "
            "(install it, e.g. 'apt-get install graphviz'), or use --format dot"
        )
    graph = py_trees.display.dot_tree(_root(tree), with_blackboard_variables=blackboard)
    return graph.create_svg().decode("utf-8")


def render(
    tree: BuiltTree | py_trees.behaviour.Behaviour, fmt: str = "unicode", blackboard: bool = False
) -> str:
    """Render in ``fmt`` (``unicode``, ``dot`` or ``svg``).

    Raises:
        ValueError: unknown format.
        GraphvizNotFoundError: ``svg`` without Graphviz.
    """
    if fmt == "unicode":
        return unicode_text(tree)
    if fmt == "dot":
        return dot_text(tree, blackboard)
    if fmt == "svg":
        return svg_text(tree, blackboard)
    raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
