"""Validation of tree specs against the registry, before anything runs.

:func:`validate` walks every tree reachable from the main tree and collects *every* problem as an
:class:`~bt_manip.framework.errors.Issue` with its place (file:line when the spec came from a file,
and the
node path) and a did-you-mean hint where one helps:

* unknown node types (primitive, condition or built-in), plugins that fail to load;
* unknown, missing, mistyped or out-of-range parameters;
* wrong child counts (composites need children, decorators exactly one, leaves none);
* unknown or cyclic subtree references;
* blackboard keys read (manifest ``reads`` or ``"{key}"`` parameters) that neither the runner
  nor any node of the tree writes (a manifest's ``reads_optional`` keys are exempt: the node
  does without them);
* two children of a ``Parallel`` that command the same resource (the fingers).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field

from bt_manip.framework.blackboard import RUNNER_KEYS
from bt_manip.framework.errors import (
    Issue,
    Place,
    PluginLoadError,
    RegistryError,
    UnknownPrimitiveError,
)
from bt_manip.framework.expansion import expansion_issues
from bt_manip.framework.manifest import Manifest, Param, blackboard_reference
from bt_manip.framework.registry import AUTOLOAD_ENV, Registry, autoload_disabled, did_you_mean
from bt_manip.framework.spec import BUILTINS, INVALID_NODE, NodeSpec, TreeSpec, child_segments
from bt_manip.framework.spec_yaml import read_tree_file


@dataclass
class _Walk:
    spec: TreeSpec
    registry: Registry
    issues: list[Issue] = field(default_factory=list)
    reads: list[tuple[str, Place]] = field(default_factory=list)
    writes: set[str] = field(default_factory=set)

    def place(self, node: NodeSpec, path: str, key: str | None = None) -> Place:
        line = None
        if node.place is not None:
            line = node.place.line
            if key is not None and key in node.param_lines:
                line = node.param_lines[key]
        return Place(self.spec.source, line, path)

    def add(self, node: NodeSpec, path: str, message: str, hint: str = "", key: str | None = None):
        self.issues.append(Issue(self.place(node, path, key), message, hint))


def _check_params(
    walk: _Walk, node: NodeSpec, path: str, params: tuple[Param, ...], what: str
) -> None:
    known = {p.name: p for p in params}
    for key, value in node.params.items():
        param = known.get(key)
        if param is None:
            hint = did_you_mean(str(key), known)
            if not hint and known:
                hint = f"{what} takes: {', '.join(known)}"
            elif not known:
                hint = f"{what} takes no parameters"
            walk.add(node, path, f"{what}: unknown parameter {key!r}", hint, key=key)
            continue
        if blackboard_reference(value) is not None and not param.bindable:
            walk.add(
                node, path, f"{what}: parameter {key!r} cannot be a blackboard reference", key=key
            )
            continue
        problem = param.check(value)
        if problem:
            walk.add(node, path, f"{what}: parameter {key!r} {problem}", key=key)
        ref_key = blackboard_reference(value)
        if ref_key is not None:
            walk.reads.append((ref_key, walk.place(node, path, key)))
    for param in params:
        if param.name not in node.params and param.bindable:
            default_key = blackboard_reference(param.default)
            if default_key is not None:
                walk.reads.append((default_key, walk.place(node, path)))
        if param.required and param.name not in node.params:
            walk.add(
                node,
                path,
                f"{what}: missing required parameter {param.name!r}",
                f"{param.name}: {param.type_name}" + (f" [{param.units}]" if param.units else ""),
            )


def _check_children(
    walk: _Walk, node: NodeSpec, path: str, low: int, high: int | None, what: str
) -> None:
    count = len(node.children)
    if high == 0 and count:
        walk.add(node, path, f"{what} is a leaf and takes no children, got {count}")
    elif high == 1 and count != 1:
        walk.add(node, path, f"{what} needs exactly one child ('child:'), got {count}")
    elif count < low:
        walk.add(node, path, f"{what} needs at least {low} child(ren) ('children:'), got {count}")


def _resources(walk: _Walk, node: NodeSpec, stack: tuple[str, ...]) -> set[str]:
    """Resources commanded anywhere under ``node`` (subtrees followed, errors ignored)."""
    if node.type == "Subtree":
        target = node.params.get("ref")
        if isinstance(target, str) and target in walk.spec.trees and target not in stack:
            return _resources(walk, walk.spec.trees[target], stack + (target,))
        return set()
    if node.type not in BUILTINS and node.type != INVALID_NODE:
        try:
            return set(walk.registry.manifest(node.type).resources or ())
        except RegistryError:
            return set()
    found: set[str] = set()
    for child in node.children:
        found |= _resources(walk, child, stack)
    return found


def _walk(walk: _Walk, node: NodeSpec, path: str, stack: tuple[str, ...]) -> None:
    if node.type == INVALID_NODE:
        return  # already reported by the parser
    builtin = BUILTINS.get(node.type)
    if builtin is not None:
        _check_params(walk, node, path, builtin.params, node.type)
        _check_children(walk, node, path, builtin.min_children, builtin.max_children, node.type)
        if node.type == "Subtree":
            target = node.params.get("ref")
            if isinstance(target, str):
                if target not in walk.spec.trees:
                    walk.add(
                        node,
                        path,
                        f"Subtree: unknown tree {target!r}",
                        did_you_mean(target, walk.spec.trees)
                        or f"trees in this document: {', '.join(walk.spec.trees)}",
                        key="ref",
                    )
                elif target in stack:
                    cycle = " -> ".join(stack[stack.index(target) :] + (target,))
                    walk.add(node, path, f"Subtree: cycle {cycle}", key="ref")
                else:
                    sub_root = walk.spec.trees[target]
                    _walk(walk, sub_root, f"{path}/{sub_root.label}", stack + (target,))
            return
        if node.type == "Parallel":
            seen: dict[str, int] = {}
            for index, child in enumerate(node.children):
                for resource in sorted(_resources(walk, child, stack)):
                    if resource in seen:
                        walk.add(
                            node,
                            path,
                            f"Parallel: children {seen[resource]} and {index} both command "
                            f"the {resource!r}",
                            "run them in a Sequence instead",
                        )
                    else:
                        seen[resource] = index
    else:
        manifest: Manifest | None = None
        try:
            manifest = walk.registry.manifest(node.type)
        except UnknownPrimitiveError:
            candidates = list(walk.registry.names()) + list(BUILTINS)
            hint = walk.registry.why_missing(node.type) or did_you_mean(node.type, candidates)
            if not hint and autoload_disabled():
                hint = f"{AUTOLOAD_ENV} is set: only the stock primitives are loaded"
            walk.add(node, path, f"unknown node type {node.type!r}", hint)
        except PluginLoadError as exc:
            walk.issues.append(Issue(walk.place(node, path), str(exc), detail=exc.traceback_text))
        except RegistryError as exc:
            walk.add(node, path, str(exc))
        if manifest is not None:
            _check_params(walk, node, path, manifest.params, node.type)
            _check_children(walk, node, path, 0, 0, node.type)
            for key in manifest.reads:
                walk.reads.append((key, walk.place(node, path)))
            walk.writes.update(manifest.writes)
    for child, segment in zip(node.children, child_segments(node.children), strict=True):
        _walk(walk, child, f"{path}/{segment}", stack)


def _reachable(spec: TreeSpec) -> set[str]:
    """Names of the trees reachable from the main tree through Subtree nodes."""
    reached, stack = {spec.main}, [spec.root]
    while stack:
        node = stack.pop()
        target = node.params.get("ref") if node.type == "Subtree" else None
        if isinstance(target, str) and target in spec.trees and target not in reached:
            reached.add(target)
            stack.append(spec.trees[target])
        stack.extend(node.children)
    return reached


def validate(
    spec: TreeSpec, registry: Registry, *, provided_keys: Iterable[str] | None = None
) -> list[Issue]:
    """Every problem of ``spec`` (empty list when it is valid).

    Args:
        spec: the tree document.
        registry: where primitive and condition names are looked up (plugins get imported).
        provided_keys: blackboard keys available before the first tick; default
            :data:`bt_manip.framework.blackboard.RUNNER_KEYS`.
    """
    walk = _Walk(spec, registry)
    if spec.main not in spec.trees:
        walk.issues.append(
            Issue(
                Place(spec.source),
                f"main tree {spec.main!r} is not defined",
                did_you_mean(spec.main, spec.trees),
            )
        )
        return walk.issues
    too_big = expansion_issues(spec)  # a tree built in Python is bounded like a file
    if too_big:
        return too_big
    _walk(walk, spec.root, spec.main, (spec.main,))
    # Trees no Subtree of the main tree reaches are checked too, each on its own.
    reached = _reachable(spec)
    for name, root in spec.trees.items():
        if name not in reached:
            _walk(walk, root, name, (name,))
    available = set(RUNNER_KEYS if provided_keys is None else provided_keys) | walk.writes
    for key, place in walk.reads:
        if key not in available:
            walk.issues.append(
                Issue(
                    place,
                    f"reads blackboard key {key!r}, which neither the runner nor any node "
                    "of this tree writes",
                    did_you_mean(key, available),
                )
            )
    return walk.issues


def validate_file(
    path: str | os.PathLike[str], registry: Registry
) -> tuple[TreeSpec | None, list[Issue]]:
    """Read and validate a tree file: structural and semantic issues together.

    Raises:
        TreeFileError: the file cannot be read.
    """
    spec, issues = read_tree_file(path)
    if spec is not None and spec.main in spec.trees:
        issues = issues + validate(spec, registry)
    return spec, issues
