"""How big a tree document is once its subtrees are inserted, and the limits on that.

A ``Subtree`` node inserts another tree of the document, so a short file can stand for a huge
or very deep tree: a chain of a thousand one-node trees is a thousand levels deep, and trees
that each use the next one twice double at every step (the tree-file form of a YAML alias
bomb). Validation, building and ticking all walk the inserted trees, recursively, so such a
document is refused before any of them runs: :func:`expansion_issues` walks the document the
way validation does (the main tree, then each tree it does not reach; a subtree already being
inserted on the current path is not inserted again), without recursion and giving up as soon
as a limit is passed.
"""

from __future__ import annotations

from bt_manip.framework.errors import Issue, Place, excerpt, shorten
from bt_manip.framework.spec import NodeSpec, TreeSpec

MAX_TREE_DEPTH = 50
"""Deepest nesting of nodes with subtrees inserted [levels, the root is level 1]; a Subtree
node counts as a level (it is a pass-through behaviour). The stock trees are under 12 deep."""
MAX_EXPANDED_NODES = 20_000
"""Most nodes that validation visits in one document with subtrees inserted (the main tree's
expansion plus those of the trees it does not reach); the stock trees have under 100."""


def _subtree_target(node: NodeSpec, spec: TreeSpec) -> str | None:
    target = node.params.get("ref") if node.type == "Subtree" else None
    return target if isinstance(target, str) and target in spec.trees else None


def _roots_as_validated(spec: TreeSpec) -> list[str]:
    """The main tree, then every tree that no Subtree reachable from it inserts."""
    if spec.main not in spec.trees:
        return list(spec.trees)
    reached, pending = {spec.main}, [spec.trees[spec.main]]
    while pending:
        node = pending.pop()
        target = _subtree_target(node, spec)
        if target is not None and target not in reached:
            reached.add(target)
            pending.append(spec.trees[target])
        pending.extend(node.children)
    return [spec.main] + [name for name in spec.trees if name not in reached]


def expansion_issues(spec: TreeSpec) -> list[Issue]:
    """The first limit ``spec`` passes with its subtrees inserted, as one issue (or none).

    Checks :data:`MAX_TREE_DEPTH` and :data:`MAX_EXPANDED_NODES`; the work is bounded by the
    latter, whatever the document.
    """
    visited = 0
    for root_name in _roots_as_validated(spec):
        # (node, depth, names of the trees being inserted on this path)
        pending: list[tuple[NodeSpec, int, tuple[str, ...]]] = [
            (spec.trees[root_name], 1, (root_name,))
        ]
        while pending:
            node, depth, inserting = pending.pop()
            visited += 1
            if depth > MAX_TREE_DEPTH:
                route = " -> ".join(inserting)
                return [
                    Issue(
                        node.place or Place(spec.source),
                        f"nodes nested deeper than {MAX_TREE_DEPTH} levels with subtrees "
                        f"inserted (from tree {excerpt(root_name)} through "
                        f"{len(inserting) - 1} subtrees: {shorten(route, 120)})",
                    )
                ]
            if visited > MAX_EXPANDED_NODES:
                return [
                    Issue(
                        spec.trees[root_name].place or Place(spec.source),
                        f"the trees have more than {MAX_EXPANDED_NODES} nodes with subtrees "
                        f"inserted (counting from tree {excerpt(root_name)}); a Subtree used "
                        "several times is inserted each time",
                    )
                ]
            target = _subtree_target(node, spec)
            if target is not None and target not in inserting:
                pending.append((spec.trees[target], depth + 1, inserting + (target,)))
            pending.extend((child, depth + 1, inserting) for child in node.children)
    return []
