"""Tree specs: the Python builder and the YAML format give the same spec; validation places."""

from __future__ import annotations

import pytest

from bt_manip.framework.errors import ValidationError
from bt_manip.framework.registry import default_registry
from bt_manip.framework.spec import (
    P,
    parallel,
    ref,
    retry,
    selector,
    sequence,
    subtree,
    timeout,
    tree,
)
from bt_manip.framework.spec_yaml import dumps, loads, parse_tree
from bt_manip.framework.validation import validate, validate_file

YAML_TREE = """\
format: 1
main: demo
trees:
  demo:
    Retry:
      attempts: 2
      child:
        Sequence:
          memory: true
          children:
            - PushFor: {duration_s: 0.5}
            - Timeout:
                duration_s: 1.5
                child: {Subtree: guarded}
  guarded:
    Selector:
      name: guard
      memory: false
      children:
        - Flag
        - HoldStill: {target: "{goal_pose}"}
"""


def python_tree():
    return tree(
        "demo",
        retry(
            sequence(
                P.PushFor(duration_s=0.5),
                timeout(subtree("guarded"), duration_s=1.5),
                memory=True,
            ),
            attempts=2,
        ),
        subtrees={
            "guarded": selector(
                P.Flag(), P.HoldStill(target=ref("goal_pose")), memory=False, name="guard"
            )
        },
    )


def test_builder_and_yaml_give_the_same_spec(registry):
    from_yaml = loads(YAML_TREE, source="demo.yaml")
    from_python = python_tree()
    assert from_yaml == from_python
    assert validate(from_yaml, registry) == []
    # and writing it back reads the same again
    assert loads(dumps(from_python)) == from_python
    assert from_yaml.root.place.line == 5  # places kept, but not part of equality


def test_yaml_and_builder_build_the_same_behaviour_tree(registry):
    import py_trees

    from bt_manip.framework.build import build

    shapes = [
        py_trees.display.unicode_tree(build(spec, registry).root)
        for spec in (loads(YAML_TREE), python_tree())
    ]
    assert shapes[0] == shapes[1]
    assert "guard" in shapes[0]


BROKEN = """\
format: 1
main: main
trees:
  main:
    Sequence:
      memory: yes please
      children:
        - PushFro: {duration_s: 1}
        - PushFor:
            duration_s: -3
            forse_n: 0.2
        - Retry:
            child: Flag
        - Timeout:
            duration_s: 2
        - Subtree: gaurded
        - HoldStill: {target: "{goal_pos}"}
        - Flag:
            children: [Fails]
  guarded:
    Subtree: guarded
"""


def test_validation_collects_every_error_with_file_line_path_and_hint(registry):
    spec, issues = parse_tree(BROKEN, source="broken.yaml")
    assert issues == []
    issues = validate(spec, registry)
    text = [str(i) for i in issues]
    expected = [
        ("broken.yaml:6 [main]", "parameter 'memory' must be bool"),
        ("broken.yaml:8 [main/PushFro]", "unknown node type 'PushFro'", "did you mean 'PushFor'?"),
        ("broken.yaml:10 [main/PushFor]", "'duration_s' = -3 is out of range [0, 10] s"),
        ("broken.yaml:11 [main/PushFor]", "unknown parameter 'forse_n'", "did you mean 'force_n'"),
        ("broken.yaml:12 [main/Retry]", "missing required parameter 'attempts'"),
        ("broken.yaml:14 [main/Timeout]", "needs exactly one child"),
        ("broken.yaml:16 [main/gaurded]", "unknown tree 'gaurded'", "did you mean 'guarded'?"),
        ("broken.yaml:17 [main/HoldStill]", "key 'goal_pos'", "did you mean 'goal_pose'"),
        ("broken.yaml:18 [main/Flag]", "is a leaf and takes no children"),
        ("broken.yaml:21 [guarded]", "Subtree: cycle guarded -> guarded"),
    ]
    for parts in expected:
        assert any(all(p in line for p in parts) for line in text), (parts, text)
    assert len(issues) == len(expected), text


def test_a_bare_name_leaf_reports_its_own_line(registry):
    """Bare names as a list item, a decorator's child and a tree root, each on its own line
    (not the line of the key above it)."""
    text = (
        "format: 1\n"  # 1
        "main: t\n"  # 2
        "trees:\n"  # 3
        "  t:\n"  # 4
        "    Retry:\n"  # 5
        "      attempts: 2\n"  # 6
        "      child:\n"  # 7
        "        Flagg\n"  # 8
        "  u:\n"  # 9
        "    Flagg\n"  # 10
        "  v:\n"  # 11
        "    Sequence:\n"  # 12
        "      memory: true\n"  # 13
        "      children:\n"  # 14
        "        -\n"  # 15
        "          Flagg\n"  # 16
        "        - Flagg\n"  # 17
    )
    spec, issues = parse_tree(text, source="bare.yaml")
    assert issues == []
    lines = [str(issue).split(": unknown node type")[0] for issue in validate(spec, registry)]
    assert lines == [
        "bare.yaml:8 [t/Flagg]",
        "bare.yaml:10 [u]",
        "bare.yaml:16 [v/Flagg#0]",
        "bare.yaml:17 [v/Flagg#1]",
    ]


def test_subtree_cycle_is_reported(registry):
    spec = tree("a", subtree("b"), subtrees={"b": sequence(subtree("a"), memory=True)})
    issues = validate(spec, registry)
    assert [i.message for i in issues] == ["Subtree: cycle a -> b -> a"]
    assert issues[0].place.node_path == "a/Sequence/a"


def test_structural_yaml_errors_are_collected_with_lines():
    text = (
        "format: 2\ntrees:\n  t:\n    Sequence:\n      memory: true\n      memory: false\n"
        "      children:\n        - {A: {}, B: {}}\n        - 42\ntreez: 1\n"
    )
    spec, issues = parse_tree(text, source="s.yaml")
    lines = [str(i) for i in issues]
    assert any(line.startswith("s.yaml:1") and "unsupported format 2" in line for line in lines)
    assert any(line.startswith("s.yaml:6") and "duplicate key 'memory'" in line for line in lines)
    assert any(line.startswith("s.yaml:8") and "one-key mapping" in line for line in lines)
    assert any(line.startswith("s.yaml:9") and "got 42" in line for line in lines)
    assert any(line.startswith("s.yaml:10") and "did you mean 'trees'" in line for line in lines)


def test_yaml_syntax_error_has_a_line():
    spec, issues = parse_tree("format: 1\ntrees:\n  t: [unclosed\n", source="x.yaml")
    assert spec is None and len(issues) == 1
    assert str(issues[0]).startswith("x.yaml:") and "YAML syntax error" in str(issues[0])


def test_parallel_children_may_not_share_the_fingers(registry):
    spec = tree("p", parallel(P.PushFor(), P.Flag(), P.Forever()))
    issues = validate(spec, registry)
    assert [i.message for i in issues] == [
        "Parallel: children 0 and 2 both command the 'fingers'",
        "reads blackboard key 'flag', which neither the runner nor any node of this tree writes",
    ]
    # a condition beside an action is fine
    assert validate(tree("q", parallel(P.Flag(), P.HoldStill())), registry) == []


def test_build_refuses_invalid_specs(registry):
    from bt_manip.framework.build import build

    with pytest.raises(ValidationError, match="unknown node type 'Nope'"):
        build(tree("t", P.Nope()), registry)


@pytest.mark.parametrize("level", [1, 2, 3, 4])
def test_stock_trees_are_valid(level):
    from bt_manip.framework.tree_catalogue import default_catalogue

    spec, issues = validate_file(
        default_catalogue().entry(f"level{level}").path(), default_registry()
    )
    assert issues == []
    names = {n.type for n in _nodes(spec)}
    assert {"Grasp", "Reposition", "ObjectGrasped"} <= names
    assert ("Rotate45" in names) == (level == 4)


def _nodes(spec):
    stack = list(spec.trees.values())
    while stack:
        node = stack.pop()
        yield node
        stack.extend(node.children)


def test_vectors_compare_equal_from_lists_and_tuples_and_default_references_count(registry):
    from bt_manip.framework.spec_yaml import loads as load_text

    text = "format: 1\ntrees:\n  t:\n    Probe: {at: [0.0, 0.1, 0.2]}\n"
    assert load_text(text) == tree("t", P.Probe(at=(0.0, 0.1, 0.2)))
    # HoldStill's default target "{goal_pose}" is a read: fine with the runner's keys only
    assert validate(tree("t", P.HoldStill()), registry) == []
    issues = validate(tree("t", P.HoldStill()), registry, provided_keys=())
    assert ["goal_pose" in i.message for i in issues] == [True]


def test_a_tree_built_in_python_is_bounded_like_a_file(registry):
    from bt_manip.framework.spec import subtree

    # 60 subtrees, each inserting the next twice: 2**60 nodes once expanded
    subtrees = {
        f"t{i}": sequence(subtree(f"t{i + 1}"), subtree(f"t{i + 1}"), memory=True)
        for i in range(1, 60)
    }
    subtrees["t60"] = P.Flag()
    spec = tree("t0", sequence(subtree("t1"), memory=True), subtrees=subtrees)
    issues = validate(spec, registry)
    assert len(issues) == 1 and "nested deeper than 50 levels" in issues[0].message
