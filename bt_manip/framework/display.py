"""Showing trees: unicode text (annotated, or with live statuses), Graphviz dot, and SVG.

All of them walk a built tree (``bt_manip.framework.build.build``), so what you see is exactly
what runs. :func:`annotated_text` (``bt-manip show``) draws py_trees' symbols and adds each
node's type (when its display name hides it) and its parameters that differ from the defaults,
then a legend of the symbols; the live view and dot/SVG are py_trees' own renderers. SVG needs
Graphviz's ``dot`` program on PATH; without it :func:`render` raises
:class:`~bt_manip.framework.errors.GraphvizNotFoundError` with the fix.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from typing import Any

import py_trees

from bt_manip.framework.build import BuiltTree
from bt_manip.framework.errors import GraphvizNotFoundError
from bt_manip.framework.manifest import Param
from bt_manip.framework.primitive import Leaf
from bt_manip.framework.spec import BUILTINS, NodeSpec, TreeSpec, child_segments

FORMATS = ("unicode", "dot", "svg")


def _root(tree: BuiltTree | py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
    return tree.root if isinstance(tree, BuiltTree) else tree


def unicode_text(tree: BuiltTree | py_trees.behaviour.Behaviour, show_status: bool = False) -> str:
    """The tree as unicode text; with ``show_status`` each node's last status is marked."""
    return py_trees.display.unicode_tree(_root(tree), show_status=show_status)


#: What py_trees' unicode symbols stand for, in the order of the legend line.
_SYMBOL_MEANINGS = (
    ("sequence_with_memory", "Sequence, memory: true"),
    ("sequence_without_memory", "Sequence, memory: false"),
    ("selector_with_memory", "Selector, memory: true"),
    ("selector_without_memory", "Selector, memory: false"),
    ("parallel", "Parallel"),
    ("decorator", "decorator or Subtree"),
    ("behaviour", "primitive or condition"),
)


def legend() -> str:
    """One line explaining py_trees' node symbols, e.g. ``{-} Sequence, memory: true``."""
    symbols = py_trees.display.unicode_symbols
    return "legend: " + "   ".join(f"{symbols[key]} {text}" for key, text in _SYMBOL_MEANINGS)


def _symbol(behaviour: py_trees.behaviour.Behaviour) -> str:
    symbols = py_trees.display.unicode_symbols
    if isinstance(behaviour, py_trees.composites.Parallel):
        return symbols["parallel"]
    if isinstance(behaviour, py_trees.decorators.Decorator):
        return symbols["decorator"]
    if isinstance(behaviour, py_trees.composites.Sequence):
        return symbols["sequence_with_memory" if behaviour.memory else "sequence_without_memory"]
    if isinstance(behaviour, py_trees.composites.Selector):
        return symbols["selector_with_memory" if behaviour.memory else "selector_without_memory"]
    return symbols["behaviour"]


def _spec_nodes(spec: TreeSpec) -> dict[str, NodeSpec]:
    """Node path -> spec node, with the paths :func:`bt_manip.framework.build.build` gives."""
    nodes: dict[str, NodeSpec] = {}

    def visit(node: NodeSpec, path: str) -> None:
        nodes[path] = node
        if node.type == "Subtree":
            target = spec.trees.get(node.params.get("ref"))
            if target is not None:
                visit(target, f"{path}/{target.label}")
            return
        for child, segment in zip(node.children, child_segments(node.children), strict=True):
            visit(child, f"{path}/{segment}")

    visit(spec.root, spec.main)
    return nodes


def _format_value(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, tuple):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    return json.dumps(value)


def _non_default(node: NodeSpec, params: tuple[Param, ...]) -> list[str]:
    """``key=value`` for each given parameter that is required or differs from its default."""
    known = {p.name: p for p in params}
    shown = []
    for key, value in node.params.items():
        param = known.get(key)
        if param is not None and not param.required and param.coerce(value) == param.default:
            continue
        shown.append(f"{key}={_format_value(value)}")
    return shown


def _annotation(behaviour: py_trees.behaviour.Behaviour, node: NodeSpec | None) -> str:
    if node is None:
        return ""
    if isinstance(behaviour, Leaf):
        params: tuple[Param, ...] = behaviour.manifest.params
    else:
        builtin = BUILTINS.get(node.type)
        params = builtin.params if builtin is not None else ()
        if node.type == "Subtree":
            ref = node.params.get("ref")
            return "(Subtree)" if ref == behaviour.name else f"(Subtree, ref={ref})"
    parts = [node.type] if node.type != behaviour.name else []
    parts += _non_default(node, params)
    return f"({', '.join(parts)})" if parts else ""


def annotated_text(tree: BuiltTree) -> str:
    """The tree as unicode text with node types, non-default parameters and a legend line.

    Example line: ``{-} grasp and carry (Sequence, memory=true)``.
    """
    spec_nodes = _spec_nodes(tree.spec)

    def lines(behaviour: py_trees.behaviour.Behaviour, depth: int) -> Iterator[str]:
        path = getattr(behaviour, "node_path", None)
        note = _annotation(behaviour, spec_nodes.get(path) if path is not None else None)
        text = f"{'    ' * depth}{_symbol(behaviour)} {behaviour.name}"
        yield f"{text} {note}" if note else text
        for child in behaviour.children:
            yield from lines(child, depth + 1)

    return "\n".join([*lines(tree.root, 0), legend()])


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
        return annotated_text(tree) if isinstance(tree, BuiltTree) else unicode_text(tree)
    if fmt == "dot":
        return dot_text(tree, blackboard)
    if fmt == "svg":
        return svg_text(tree, blackboard)
    raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
