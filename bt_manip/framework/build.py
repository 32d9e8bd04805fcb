"""Instantiate a validated :class:`~bt_manip.framework.spec.TreeSpec` into py_trees behaviours.

There is one path from spec to behaviours, whichever way the spec was written (Python builder
or YAML file)::

    built = build(spec, registry, context)   # validates first; raises ValidationError
    built.root                               # a py_trees behaviour, ready to tick

Every behaviour gets a ``node_path`` attribute (``level1/Retry/Sequence/Grasp``) used by the event
log, the timeline and error messages.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import py_trees

from bt_manip.framework.blackboard import new_namespace
from bt_manip.framework.clock import SimulationClock
from bt_manip.framework.context import Context
from bt_manip.framework.decorators import SimTimeout
from bt_manip.framework.errors import ValidationError
from bt_manip.framework.primitive import Leaf
from bt_manip.framework.registry import Registry
from bt_manip.framework.spec import BUILTINS, NodeSpec, TreeSpec, child_segments
from bt_manip.framework.validation import validate


@dataclass
class BuiltTree:
    """A tree ready to tick.

    Attributes:
        spec: the spec it was built from.
        root: the root behaviour.
        context: the context every node shares.
        namespace: blackboard namespace of this tree (e.g. ``/level1``).
        nodes: node path -> behaviour, in tick (depth-first) order.
    """

    spec: TreeSpec
    root: py_trees.behaviour.Behaviour
    context: Context
    namespace: str
    nodes: dict[str, py_trees.behaviour.Behaviour] = field(default_factory=dict)

    def leaves(self) -> Iterator[Leaf]:
        """The primitive and condition nodes."""
        return (n for n in self.nodes.values() if isinstance(n, Leaf))


def _parallel_policy(params: dict) -> py_trees.common.ParallelPolicy.Base:
    if params.get("policy", "all") == "one":
        return py_trees.common.ParallelPolicy.SuccessOnOne()
    return py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=params.get("synchronise", True))


class _Builder:
    def __init__(self, spec: TreeSpec, registry: Registry, context: Context, namespace: str):
        self.spec, self.registry, self.context, self.namespace = spec, registry, context, namespace
        self.nodes: dict[str, py_trees.behaviour.Behaviour] = {}

    def build(self, node: NodeSpec, path: str) -> py_trees.behaviour.Behaviour:
        builtin = BUILTINS.get(node.type)
        if builtin is None:
            cls = self.registry.get(node.type)
            behaviour: py_trees.behaviour.Behaviour = cls(
                node.label,
                params=node.params,
                context=self.context,
                node_path=path,
                blackboard_namespace=self.namespace,
            )
            self.nodes[path] = behaviour
            return behaviour
        params = {k: builtin.param(k).coerce(v) for k, v in node.params.items()}  # type: ignore[union-attr]
        label = node.label
        if path == self.spec.main and node.name is None:
            label = self.spec.main  # an unnamed root shows the tree's name
        if node.type == "Subtree":
            target = params["ref"]
            placeholder = py_trees.decorators.PassThrough  # marks the subtree boundary
            self.nodes[path] = None  # type: ignore[assignment] - keep depth-first order
            sub_root = self.spec.trees[target]
            child = self.build(sub_root, f"{path}/{sub_root.label}")
            behaviour = placeholder(name=label, child=child)
            behaviour.node_path = path  # type: ignore[attr-defined]
            self.nodes[path] = behaviour
            return behaviour
        self.nodes[path] = None  # type: ignore[assignment]
        children = [
            self.build(child, f"{path}/{segment}")
            for child, segment in zip(node.children, child_segments(node.children), strict=True)
        ]
        if node.type == "Sequence":
            behaviour = py_trees.composites.Sequence(
                label, memory=params["memory"], children=children
            )
        elif node.type == "Selector":
            behaviour = py_trees.composites.Selector(
                label, memory=params["memory"], children=children
            )
        elif node.type == "Parallel":
            behaviour = py_trees.composites.Parallel(
                label, policy=_parallel_policy(params), children=children
            )
        elif node.type == "Retry":
            behaviour = py_trees.decorators.Retry(
                label, children[0], num_failures=params["attempts"]
            )
        elif node.type == "Repeat":
            behaviour = py_trees.decorators.Repeat(label, children[0], num_success=params["count"])
        elif node.type == "Timeout":
            behaviour = SimTimeout(label, children[0], params["duration_s"], self.context.clock)
        elif node.type == "Inverter":
            behaviour = py_trees.decorators.Inverter(label, children[0])
        elif node.type == "ForceSuccess":
            behaviour = py_trees.decorators.FailureIsSuccess(label, children[0])
        else:  # pragma: no cover - BUILTINS and this switch are kept in step by tests
            raise AssertionError(f"no builder for built-in {node.type}")
        behaviour.node_path = path  # type: ignore[attr-defined]
        self.nodes[path] = behaviour
        return behaviour


def build(
    spec: TreeSpec,
    registry: Registry,
    context: Context | None = None,
    *,
    namespace: str | None = None,
) -> BuiltTree:
    """Validate ``spec`` and instantiate it.

    Args:
        spec: the tree document (its ``main`` tree is built, subtrees inlined).
        registry: where node types are looked up.
        context: shared by every node; a bare :class:`Context` (simulation clock, no platform)
            when omitted, which is enough for display.
        namespace: blackboard namespace; default a fresh ``/<main>``.

    Raises:
        ValidationError: the spec has problems (all are listed).
    """
    issues = validate(spec, registry)
    if issues:
        raise ValidationError(issues)
    context = context if context is not None else Context(clock=SimulationClock())
    namespace = namespace or new_namespace(spec.main)
    builder = _Builder(spec, registry, context, namespace)
    root = builder.build(spec.root, spec.main)
    return BuiltTree(spec, root, context, namespace, builder.nodes)
