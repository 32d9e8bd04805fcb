"""Tree specs: the one description of a tree that the Python builder and tree files both produce.

A :class:`TreeSpec` is plain data (frozen dataclasses): named trees, each a :class:`NodeSpec`
whose ``type`` is a built-in composite/decorator (:data:`BUILTINS`) or a registered primitive or
condition name. Where a node came from (file, line) is kept in ``place`` and excluded from
equality, so a tree written in Python and the same tree read from YAML compare equal::

    from bt_manip.framework.spec import P, retry, sequence, tree

    spec = tree(
        "level1",
        retry(
            sequence(P.Grasp(), P.Reposition(target="{goal_pose}", hold=True), memory=True),
            attempts=3,
        ),
    )

Composites state their memory semantics explicitly (``memory=True`` resumes at the running
child; ``memory=False`` re-ticks earlier children every tick, which is how guards are written).
Parameter values may be ``"{key}"`` blackboard references (see :func:`ref`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from bt_manip.framework.errors import Place
from bt_manip.framework.manifest import Param

FORMAT_VERSION = 1

#: Node type of a placeholder for a node a tree file failed to describe (validation skips it).
INVALID_NODE = "<invalid>"


def _frozen(value: Any) -> Any:
    """Lists (from YAML) and tuples (from Python) compare equal: both become tuples."""
    if isinstance(value, list | tuple):
        return tuple(_frozen(v) for v in value)
    return value


@dataclass(frozen=True)
class NodeSpec:
    """One node of a tree.

    Attributes:
        type: built-in (``Sequence``, ``Timeout``, ``Subtree`` ...) or registered name.
        params: parameter values by name (literals or ``"{key}"`` references).
        children: child nodes (composites: several, decorators: one, leaves: none).
        name: display name; default the type (or the subtree reference).
        place: where the node was defined (not part of equality).
        param_lines: line of each parameter in its file (not part of equality).
    """

    type: str
    params: Mapping[str, Any] = field(default_factory=dict)
    children: tuple[NodeSpec, ...] = ()
    name: str | None = None
    place: Place | None = field(default=None, compare=False, repr=False)
    param_lines: Mapping[str, int] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.type, str) or not self.type:
            raise TypeError(f"NodeSpec.type must be a non-empty string, got {self.type!r}")
        if self.name is not None and not isinstance(self.name, str):
            raise TypeError(f"NodeSpec.name must be a string, got {self.name!r}")
        object.__setattr__(
            self, "params", {key: _frozen(value) for key, value in dict(self.params).items()}
        )
        children = tuple(self.children)
        for child in children:
            if not isinstance(child, NodeSpec):
                raise TypeError(f"{self.type}: children must be NodeSpecs, got {child!r}")
        object.__setattr__(self, "children", children)

    @property
    def label(self) -> str:
        """Display name: ``name``, else the subtree reference for Subtree, else the type."""
        if self.name:
            return self.name
        if self.type == "Subtree" and isinstance(self.params.get("ref"), str):
            return self.params["ref"]
        return self.type

    def __hash__(self) -> int:
        return hash((self.type, self.name, len(self.children)))


@dataclass(frozen=True)
class TreeSpec:
    """A tree document: named trees, one of which (``main``) is the tree to run.

    Attributes:
        trees: name -> root node; other trees serve as subtrees (``Subtree(ref=name)``).
        main: name of the tree to run.
        format: file-format version (1).
        source: file it was read from (not part of equality).
        description: free text.
    """

    trees: Mapping[str, NodeSpec]
    main: str
    format: int = FORMAT_VERSION
    source: str | None = field(default=None, compare=False)
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "trees", dict(self.trees))

    @property
    def root(self) -> NodeSpec:
        """The main tree's root node."""
        return self.trees[self.main]

    def __hash__(self) -> int:
        return hash((self.main, tuple(self.trees)))


@dataclass(frozen=True)
class Builtin:
    """A built-in composite or decorator.

    Attributes:
        name: node type.
        role: ``composite``, ``decorator`` or ``subtree``.
        summary: one line.
        params: its typed parameters.
        min_children / max_children: allowed child count (``None``: unbounded).
    """

    name: str
    role: str
    summary: str
    params: tuple[Param, ...] = ()
    min_children: int = 0
    max_children: int | None = 0

    def param(self, name: str) -> Param | None:
        """The parameter called ``name``, or ``None``."""
        return next((p for p in self.params if p.name == name), None)


_MEMORY = Param(
    "memory",
    bool,
    "true: resume at the running child; false: re-tick from the first child every tick",
)

BUILTINS: dict[str, Builtin] = {
    b.name: b
    for b in (
        Builtin(
            "Sequence",
            "composite",
            "Run children in order; fail at the first failure.",
            (_MEMORY,),
            1,
            None,
        ),
        Builtin(
            "Selector",
            "composite",
            "Try children in priority order; succeed at the first success.",
            (_MEMORY,),
            1,
            None,
        ),
        Builtin(
            "Parallel",
            "composite",
            "Tick all children every tick; children may not share resources (fingers).",
            (
                Param(
                    "policy",
                    str,
                    "all: succeed when every child has; one: when any child has",
                    default="all",
                    choices=("all", "one"),
                ),
                Param(
                    "synchronise",
                    bool,
                    "with policy all: do not re-tick children that already succeeded",
                    default=True,
                ),
            ),
            1,
            None,
        ),
        Builtin(
            "Retry",
            "decorator",
            "Restart the child after a failure, up to `attempts` runs in total.",
            (Param("attempts", int, "total number of runs", bounds=(1, None)),),
            1,
            1,
        ),
        Builtin(
            "Repeat",
            "decorator",
            "Restart the child after each success until `count` successes (-1: forever).",
            (Param("count", int, "successes needed; -1 repeats forever", bounds=(-1, None)),),
            1,
            1,
        ),
        Builtin(
            "Timeout",
            "decorator",
            "Fail and halt the child if it runs longer than `duration_s` of SIMULATION time.",
            (Param("duration_s", float, "time limit", units="s", bounds=(0.0, None)),),
            1,
            1,
        ),
        Builtin("Inverter", "decorator", "Swap the child's SUCCESS and FAILURE.", (), 1, 1),
        Builtin("ForceSuccess", "decorator", "Turn the child's FAILURE into SUCCESS.", (), 1, 1),
        Builtin(
            "Subtree",
            "subtree",
            "Insert another tree of the same document by name.",
            (Param("ref", str, "name of the tree to insert", bindable=False),),
            0,
            0,
        ),
    )
}


# ---------------------------------------------------------------------- builder API
def ref(key: str) -> str:
    """A blackboard reference to ``key`` for a parameter value: ``ref("goal_pose")``."""
    if not isinstance(key, str) or not key:
        raise ValueError(f"key must be a non-empty string, got {key!r}")
    return "{" + key + "}"


def leaf(type: str, *, name: str | None = None, **params: Any) -> NodeSpec:
    """A primitive or condition node: ``leaf("Grasp", normal_force_n=0.5)``."""
    return NodeSpec(type=type, params=params, name=name)


class _LeafFactories:
    """``P.Grasp(**params)`` is ``leaf("Grasp", **params)``; ``P["acme.Pinch"]`` for dotted
    names."""

    def __getattr__(self, type_name: str) -> Any:
        if type_name.startswith("_"):
            raise AttributeError(type_name)
        return self[type_name]

    def __getitem__(self, type_name: str) -> Any:
        def factory(*, name: str | None = None, **params: Any) -> NodeSpec:
            return leaf(type_name, name=name, **params)

        factory.__name__ = type_name
        return factory


#: Leaf factories: ``P.Grasp()``, ``P.ObjectGrasped()``, ``P["acme.PinchGrasp"](...)``.
P = _LeafFactories()


def sequence(*children: NodeSpec, memory: bool, name: str | None = None) -> NodeSpec:
    """Run children in order; ``memory`` must be stated (see module docstring)."""
    return NodeSpec("Sequence", {"memory": memory}, children, name)


def selector(*children: NodeSpec, memory: bool, name: str | None = None) -> NodeSpec:
    """Try children in priority order; ``memory`` must be stated."""
    return NodeSpec("Selector", {"memory": memory}, children, name)


def parallel(
    *children: NodeSpec, policy: str = "all", synchronise: bool = True, name: str | None = None
) -> NodeSpec:
    """Tick all children each tick; ``policy`` ``all`` or ``one``."""
    return NodeSpec("Parallel", {"policy": policy, "synchronise": synchronise}, children, name)


def retry(child: NodeSpec, *, attempts: int, name: str | None = None) -> NodeSpec:
    """Run ``child`` up to ``attempts`` times until it succeeds."""
    return NodeSpec("Retry", {"attempts": attempts}, (child,), name)


def repeat(child: NodeSpec, *, count: int, name: str | None = None) -> NodeSpec:
    """Run ``child`` until it succeeded ``count`` times (-1: forever)."""
    return NodeSpec("Repeat", {"count": count}, (child,), name)


def timeout(child: NodeSpec, *, duration_s: float, name: str | None = None) -> NodeSpec:
    """Fail ``child`` after ``duration_s`` seconds of simulation time."""
    return NodeSpec("Timeout", {"duration_s": duration_s}, (child,), name)


def inverter(child: NodeSpec, *, name: str | None = None) -> NodeSpec:
    """Swap the child's SUCCESS and FAILURE."""
    return NodeSpec("Inverter", {}, (child,), name)


def force_success(child: NodeSpec, *, name: str | None = None) -> NodeSpec:
    """Turn the child's FAILURE into SUCCESS."""
    return NodeSpec("ForceSuccess", {}, (child,), name)


def subtree(ref_name: str, *, name: str | None = None) -> NodeSpec:
    """Insert the document's tree called ``ref_name``."""
    return NodeSpec("Subtree", {"ref": ref_name}, (), name)


def tree(
    main: str,
    root: NodeSpec,
    *,
    subtrees: Mapping[str, NodeSpec] | None = None,
    description: str = "",
) -> TreeSpec:
    """A document whose main tree ``main`` is ``root``, with optional named subtrees."""
    trees = {main: root}
    for key, value in (subtrees or {}).items():
        if key == main:
            raise ValueError(f"subtrees: name {key!r} is the main tree's name")
        trees[key] = value
    return TreeSpec(trees=trees, main=main, description=description)


# ---------------------------------------------------------------------- node paths
def child_segments(children: tuple[NodeSpec, ...]) -> list[str]:
    """Path segment of each child: its label, suffixed ``#i`` (child index) when not unique."""
    labels = [c.label for c in children]
    return [
        label if labels.count(label) == 1 else f"{label}#{index}"
        for index, label in enumerate(labels)
    ]


__all__ = [
    "BUILTINS",
    "Builtin",
    "FORMAT_VERSION",
    "INVALID_NODE",
    "NodeSpec",
    "P",
    "TreeSpec",
    "force_success",
    "inverter",
    "leaf",
    "parallel",
    "ref",
    "repeat",
    "retry",
    "selector",
    "sequence",
    "subtree",
    "timeout",
    "tree",
]
