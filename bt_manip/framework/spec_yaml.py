"""The YAML tree format (``format: 1``): read with line numbers, write back.

A file holds one document::

    format: 1
    main: level1            # optional when there is only one tree
    description: free text  # optional
    trees:
      level1:
        Retry:
          attempts: 3
          child:
            Sequence:
              memory: true
              children:
                - Grasp                      # a leaf without parameters
                - Reposition: {target: "{goal_pose}", hold: true}
      other:
        Subtree: level1                      # shorthand for {Subtree: {ref: level1}}

A node is either a bare name (a leaf without parameters) or a one-key mapping ``{Type: body}``.
In the body, ``name`` sets the display name, ``children`` (composites) or ``child`` (decorators)
hold the children, and every other key is a parameter. See ``docs/tree_format.md``.

Reading never stops at the first problem: structural problems are collected as
:class:`~bt_manip.framework.errors.Issue` (with file and line) and the broken node becomes an
``<invalid>`` placeholder, so validation can still report everything else.

A file is bounded before it is trusted: at most :data:`MAX_TREE_FILE_BYTES` are read, anchors
and aliases are refused while composing (nothing is ever expanded), and so is nesting deeper than
:data:`MAX_NESTING_DEPTH` or a document of more than :data:`MAX_YAML_NODES` values, each as one
issue with the file and line. Messages quote values as short excerpts
(:func:`~bt_manip.framework.errors.excerpt`), never a whole node. A document whose trees, with
their subtrees inserted, pass the limits of :mod:`bt_manip.framework.expansion` is refused too
(no spec is returned), so validation and building never meet it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from bt_manip.framework.errors import (
    Issue,
    Place,
    TreeFileError,
    ValidationError,
    excerpt,
    shorten,
)
from bt_manip.framework.expansion import expansion_issues
from bt_manip.framework.registry import did_you_mean
from bt_manip.framework.spec import BUILTINS, FORMAT_VERSION, INVALID_NODE, NodeSpec, TreeSpec

TOP_LEVEL_KEYS = ("format", "main", "description", "trees")
STRUCTURE_KEYS = ("name", "child", "children")

MAX_TREE_FILE_BYTES = 1024 * 1024
"""Largest tree file read [bytes] (1 MiB; the stock trees are under 4 KiB)."""
MAX_NESTING_DEPTH = 100
"""Deepest nesting of YAML mappings and lists [levels]; a tree node takes about three (its
``{Type: body}`` mapping, the body, the ``children`` list), so this allows ~30 tree levels."""
MAX_YAML_NODES = 10_000
"""Most YAML values (scalars, mappings, lists) in one document; a leaf with two parameters
takes about seven, the largest stock tree 185. Bounds the time and memory of reading
(well under a second) whatever the file holds."""


class RefusedYAMLError(yaml.MarkedYAMLError):
    """Well-formed YAML that tree files refuse: an anchor or alias, nesting deeper than
    :data:`MAX_NESTING_DEPTH`, more than :data:`MAX_YAML_NODES` values, or a value Python cannot
    hold (an integer of more than 4300 digits); ``problem_mark`` is where."""


class _MarkedMap(dict):
    """A mapping that remembers its own line, each key's and each value's line (1-based)."""

    line: int
    key_lines: dict[Any, int]
    value_lines: dict[Any, int]
    duplicates: list[tuple[Any, int]]


class _MarkedList(list):
    """A list that remembers its own line and each item's line (1-based)."""

    line: int
    item_lines: list[int]


class _MarkedLoader(yaml.SafeLoader):
    """SafeLoader whose mappings and sequences keep line marks, refusing anchors and aliases and
    counting nesting depth and values while composing (before anything is constructed)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            self._refuse(
                f"alias *{shorten(str(event.anchor))} is not allowed: tree files take no "
                "anchors or aliases (write the value out)",
                event,
            )
        if event.anchor is not None:
            self._refuse(
                f"anchor &{shorten(str(event.anchor))} is not allowed: tree files take no "
                "anchors or aliases (write the value out)",
                event,
            )
        self._nodes += 1
        if self._nodes > MAX_YAML_NODES:
            self._refuse(f"more than {MAX_YAML_NODES} YAML values in one tree file", event)
        if not isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > MAX_NESTING_DEPTH:
            self._refuse(f"mappings and lists nested deeper than {MAX_NESTING_DEPTH} levels", event)
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    @staticmethod
    def _refuse(problem: str, event: yaml.Event) -> None:
        raise RefusedYAMLError(problem=problem, problem_mark=event.start_mark)

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        """Construct as SafeLoader does; a value Python refuses (e.g. an integer of more than
        4300 digits) becomes a :class:`RefusedYAMLError` at its line, not a bare ValueError."""
        try:
            return super().construct_object(node, deep=deep)
        except ValueError as exc:
            reason = shorten(str(exc).split(";")[0], 100)
            raise RefusedYAMLError(
                problem=f"cannot read the value {excerpt(node.value, 30)}: {reason}",
                problem_mark=node.start_mark,
            ) from None


def _construct_mapping(loader: _MarkedLoader, node: yaml.MappingNode) -> _MarkedMap:
    loader.flatten_mapping(node)
    result = _MarkedMap()
    result.line = node.start_mark.line + 1
    result.key_lines = {}
    result.value_lines = {}
    result.duplicates = []
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "found an unhashable mapping key", key_node.start_mark
            ) from None
        line = key_node.start_mark.line + 1
        if key in result:
            result.duplicates.append((key, line))
        result[key] = loader.construct_object(value_node, deep=True)
        result.key_lines[key] = line
        result.value_lines[key] = value_node.start_mark.line + 1
    return result


def _construct_sequence(loader: _MarkedLoader, node: yaml.SequenceNode) -> _MarkedList:
    result = _MarkedList(loader.construct_object(child, deep=True) for child in node.value)
    result.line = node.start_mark.line + 1
    result.item_lines = [child.start_mark.line + 1 for child in node.value]
    return result


_MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


def _plain(value: Any) -> Any:
    """Marked containers -> plain dicts / lists (for parameter values)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


class _Parser:
    def __init__(self, source: str | None) -> None:
        self.source = source
        self.issues: list[Issue] = []

    def place(self, line: int | None, path: str | None = None) -> Place:
        return Place(self.source, line, path)

    def issue(self, line: int | None, path: str | None, message: str, hint: str = "") -> None:
        self.issues.append(Issue(self.place(line, path), message, hint))

    def _check_duplicates(self, mapping: Any, path: str | None) -> None:
        for key, line in getattr(mapping, "duplicates", []):
            self.issue(
                line, path, f"duplicate key {excerpt(key)} (the earlier value would be ignored)"
            )

    def document(self, data: Any) -> TreeSpec | None:
        if not isinstance(data, dict):
            self.issue(
                getattr(data, "line", 1),
                None,
                "a tree file must be a mapping with 'format: 1' and 'trees:'",
            )
            return None
        self._check_duplicates(data, None)
        lines = getattr(data, "key_lines", {})
        for key in data:
            if key not in TOP_LEVEL_KEYS:
                self.issue(
                    lines.get(key),
                    None,
                    f"unknown top-level key {excerpt(key)}",
                    did_you_mean(shorten(str(key)), TOP_LEVEL_KEYS),
                )
        version = data.get("format")
        if version is None:
            self.issue(data.line, None, f"missing 'format: {FORMAT_VERSION}'")
        elif version != FORMAT_VERSION or isinstance(version, bool):
            self.issue(
                lines.get("format"),
                None,
                f"unsupported format {excerpt(version)}; this bt_manip reads format "
                f"{FORMAT_VERSION}",
            )
        trees_data = data.get("trees")
        if not isinstance(trees_data, dict) or not trees_data:
            self.issue(
                lines.get("trees", data.line),
                None,
                "'trees' must be a mapping of tree name -> root node",
            )
            return None
        self._check_duplicates(trees_data, None)
        tree_lines = getattr(trees_data, "key_lines", {})
        trees: dict[str, NodeSpec] = {}
        for tree_name, node_data in trees_data.items():
            if not isinstance(tree_name, str) or not tree_name:
                self.issue(
                    tree_lines.get(tree_name),
                    None,
                    f"tree names must be strings, got {excerpt(tree_name)}",
                )
                continue
            root_line = trees_data.value_lines.get(tree_name, tree_lines.get(tree_name))
            trees[tree_name] = self.node(node_data, tree_name, root_line)
        main = data.get("main")
        if main is None:
            if len(trees) > 1:
                self.issue(
                    data.line,
                    None,
                    f"several trees ({', '.join(trees)}): say which to run with 'main:'",
                )
            main = next(iter(trees), "")
        elif not isinstance(main, str) or main not in trees:
            self.issue(
                lines.get("main"),
                None,
                f"main tree {excerpt(main)} is not in 'trees'",
                did_you_mean(shorten(str(main)), trees),
            )
        description = data.get("description", "")
        return TreeSpec(
            trees=trees,
            main=main if isinstance(main, str) else "",
            source=self.source,
            description=description if isinstance(description, str) else "",
        )

    def invalid(self, line: int | None, path: str) -> NodeSpec:
        return NodeSpec(INVALID_NODE, place=self.place(line, path))

    def node(self, data: Any, path: str, line: int | None) -> NodeSpec:
        if isinstance(data, str):
            return NodeSpec(data, place=self.place(line, path))
        if not isinstance(data, dict) or len(data) != 1:
            got = (
                f"a mapping with {len(data)} keys ({shorten(', '.join(map(str, data)))})"
                if isinstance(data, dict)
                else excerpt(data)
            )
            self.issue(
                getattr(data, "line", line),
                path,
                f"a node must be a name or a one-key mapping {{Type: body}}, got {got}",
            )
            return self.invalid(getattr(data, "line", line), path)
        ((node_type, body),) = data.items()
        line = getattr(data, "key_lines", {}).get(node_type, line)
        if not isinstance(node_type, str):
            self.issue(line, path, f"node type must be a string, got {excerpt(node_type)}")
            return self.invalid(line, path)
        if node_type == "Subtree" and isinstance(body, str):
            body = {"ref": body}
        if body is None:
            body = {}
        if not isinstance(body, dict):
            self.issue(
                line,
                path,
                f"{node_type}: the body must be a mapping of parameters, got {excerpt(body)}",
            )
            return self.invalid(line, path)
        self._check_duplicates(body, path)
        key_lines = getattr(body, "key_lines", {})
        name = body.get("name")
        if name is not None and not isinstance(name, str):
            self.issue(key_lines.get("name"), path, f"{node_type}: 'name' must be a string")
            name = None
        params = {k: _plain(v) for k, v in body.items() if k not in STRUCTURE_KEYS}
        param_lines = {k: key_lines.get(k, line) for k in params}
        node_path = path
        children_data: list[tuple[Any, int | None]] = []
        if "children" in body:
            items = body["children"]
            if not isinstance(items, list):
                self.issue(
                    key_lines.get("children"),
                    path,
                    f"{node_type}: 'children' must be a list of nodes",
                )
            else:
                item_lines = getattr(items, "item_lines", [None] * len(items))
                children_data += list(zip(items, item_lines, strict=True))
        if "child" in body:
            builtin = BUILTINS.get(node_type)
            if builtin is not None and builtin.role == "composite":
                self.issue(
                    key_lines.get("child"),
                    path,
                    f"{node_type} takes 'children' (a list), not 'child'",
                )
            child_line = getattr(body, "value_lines", {}).get("child", key_lines.get("child"))
            children_data.append((body["child"], child_line))
        # Child paths need sibling labels, so build children first with provisional paths.
        provisional = [self.node_shallow_label(d) for d, _ in children_data]
        segments = _segments(provisional)
        children = tuple(
            self.node(d, f"{node_path}/{segment}", ln)
            for (d, ln), segment in zip(children_data, segments, strict=True)
        )
        return NodeSpec(
            node_type,
            params,
            children,
            name,
            place=self.place(line, node_path),
            param_lines=param_lines,
        )

    @staticmethod
    def node_shallow_label(data: Any) -> str:
        if isinstance(data, str):
            return data
        if isinstance(data, dict) and len(data) == 1:
            ((node_type, body),) = data.items()
            if isinstance(body, dict) and isinstance(body.get("name"), str):
                return body["name"]
            if node_type == "Subtree":
                if isinstance(body, str):
                    return body
                if isinstance(body, dict) and isinstance(body.get("ref"), str):
                    return body["ref"]
            return str(node_type)
        return INVALID_NODE


def _segments(labels: list[str]) -> list[str]:
    """Same rule as :func:`bt_manip.framework.spec.child_segments`."""
    return [
        label if labels.count(label) == 1 else f"{label}#{index}"
        for index, label in enumerate(labels)
    ]


def parse_tree(text: str, source: str | None = None) -> tuple[TreeSpec | None, list[Issue]]:
    """Parse YAML ``text``; return the spec (``None`` if unreadable) and structural issues.

    Args:
        text: the YAML document.
        source: file name used in places (``None`` for strings).
    """
    parser = _Parser(source)
    try:
        data = yaml.load(text, Loader=_MarkedLoader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = shorten(getattr(exc, "problem", None) or str(exc).splitlines()[0], 200)
        if not isinstance(exc, RefusedYAMLError):
            problem = f"YAML syntax error: {problem}"
        return None, [Issue(Place(source, line), problem)]
    except RecursionError:  # a safety net: MAX_NESTING_DEPTH stops nesting well before this
        return None, [Issue(Place(source, None), "mappings and lists nested too deep")]
    spec = parser.document(data)
    if spec is not None:
        too_big = expansion_issues(spec)
        if too_big:  # validating or building it would recurse too deep or take too long
            return None, parser.issues + too_big
    return spec, parser.issues


def read_tree_file(path: str | os.PathLike[str]) -> tuple[TreeSpec | None, list[Issue]]:
    """Read a tree file; like :func:`parse_tree`, with the file name in every place.

    Raises:
        TreeFileError: the file does not exist, cannot be read, is larger than
            :data:`MAX_TREE_FILE_BYTES` or is not UTF-8 text.
    """
    path = Path(path)
    try:
        with path.open("rb") as stream:
            data = stream.read(MAX_TREE_FILE_BYTES + 1)  # never more, whatever the file is
    except FileNotFoundError:
        raise TreeFileError(f"{path}: no such tree file") from None
    except OSError as exc:
        raise TreeFileError(f"{path}: cannot read tree file: {exc.strerror}") from None
    if len(data) > MAX_TREE_FILE_BYTES:
        raise TreeFileError(
            f"{path}: tree file larger than {MAX_TREE_FILE_BYTES // 1024} KiB "
            f"({MAX_TREE_FILE_BYTES} bytes), the most a tree file may have"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TreeFileError(
            f"{path}: not a UTF-8 text (YAML) file: byte {exc.object[exc.start]:#04x} at offset "
            f"{exc.start}"
        ) from None
    return parse_tree(text, source=str(path))


def loads(text: str, source: str | None = None) -> TreeSpec:
    """Parse YAML text into a spec (structure only; see
    :func:`bt_manip.framework.validation.validate`).

    Raises:
        ValidationError: the text has structural problems (all of them are listed).
    """
    spec, issues = parse_tree(text, source)
    if issues or spec is None:
        raise ValidationError(issues)
    return spec


def load(path: str | os.PathLike[str]) -> TreeSpec:
    """Read a tree file into a spec (structure only).

    Raises:
        TreeFileError: the file cannot be read.
        ValidationError: the file has structural problems.
    """
    spec, issues = read_tree_file(path)
    if issues or spec is None:
        raise ValidationError(issues)
    return spec


# ---------------------------------------------------------------------- writing
def node_to_data(node: NodeSpec) -> Any:
    """The YAML data of one node (inverse of reading)."""
    builtin = BUILTINS.get(node.type)
    if node.type == "Subtree" and node.name is None and set(node.params) == {"ref"}:
        return {"Subtree": node.params["ref"]}
    body: dict[str, Any] = {}
    if node.name is not None:
        body["name"] = node.name
    body.update({k: _listed(v) for k, v in node.params.items()})
    if node.children:
        if builtin is not None and builtin.role == "decorator" and len(node.children) == 1:
            body["child"] = node_to_data(node.children[0])
        else:
            body["children"] = [node_to_data(c) for c in node.children]
    if not body and builtin is None:
        return node.type
    return {node.type: body}


def _listed(value: Any) -> Any:
    """Tuples back to YAML lists."""
    if isinstance(value, tuple):
        return [_listed(v) for v in value]
    return value


def dumps(spec: TreeSpec) -> str:
    """YAML text of ``spec``; ``loads(dumps(spec)) == spec``."""
    data: dict[str, Any] = {"format": spec.format, "main": spec.main}
    if spec.description:
        data["description"] = spec.description
    data["trees"] = {name: node_to_data(root) for name, root in spec.trees.items()}
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)
