"""Composability: optional blackboard reads, unknown types with autoload off, the timeline's
order, and `show`'s annotated text (fakes only, no simulator)."""

from __future__ import annotations

import pytest
from py_trees.common import Status

from bt_manip.framework.build import build
from bt_manip.framework.display import annotated_text, legend
from bt_manip.framework.manifest import Manifest
from bt_manip.framework.primitive import Primitive
from bt_manip.framework.registry import AUTOLOAD_ENV, Registry
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.spec import P, force_success, retry, sequence, subtree, tree
from bt_manip.framework.validation import validate
from bt_manip.primitives.reposition import Reposition
from bt_manip.testing.fakes import FakePose, make_fake_context


class PlanLater(Primitive):
    """Reads ``plan`` when some node wrote it, does without otherwise."""

    manifest = Manifest(
        name="PlanLater", summary="Use a plan if there is one.", reads_optional=("plan",)
    )
    seen: list = []

    def on_running(self) -> Status:
        type(self).seen.append(self.read("plan", "no plan"))
        return Status.SUCCESS


class OtherGrasp(Primitive):
    """A grasp from another package: writes ``grasp`` but not ``carry_orientation``."""

    manifest = Manifest(name="OtherGrasp", summary="Grasp differently.", writes=("grasp",))


def test_optional_read_without_writer_is_valid_and_reads_the_default(registry):
    registry.register(PlanLater)
    spec = tree("t", P.PlanLater())
    assert validate(spec, registry) == []
    PlanLater.seen = []
    built = build(spec, registry, make_fake_context())
    result = Runner(
        built, goal_pose=FakePose(), level=1, config=RunnerConfig(duration_s=0.01)
    ).run()
    assert result.tree_status == "SUCCESS" and PlanLater.seen == ["no plan"]


def test_reposition_after_a_grasp_without_carry_orientation_validates():
    registry = Registry()
    registry.register(OtherGrasp)
    registry.register(Reposition)
    assert "carry_orientation" in Reposition.manifest.reads_optional
    assert "carry_orientation" not in Reposition.manifest.reads
    spec = tree("t", sequence(P.OtherGrasp(), P.Reposition(target="{goal_pose}"), memory=True))
    assert validate(spec, registry) == []


def test_required_reads_without_writer_are_still_reported(registry):
    [issue] = validate(tree("t", P.Flag()), registry)  # Flag reads 'flag', nothing writes it
    assert "reads blackboard key 'flag'" in issue.message


def test_manifest_optional_reads_are_described_and_disjoint_from_reads():
    assert "reads if present: plan" in PlanLater.manifest.describe()
    assert PlanLater.manifest.to_dict()["reads_optional"] == ["plan"]
    with pytest.raises(TypeError, match="in both reads and reads_optional"):
        Manifest(name="Both", summary="both", reads=("plan",), reads_optional=("plan",))


def test_unknown_type_says_when_plugin_autoload_is_off(registry, monkeypatch):
    monkeypatch.delenv(AUTOLOAD_ENV, raising=False)
    [issue] = validate(tree("t", P.Wiggle()), registry)
    assert AUTOLOAD_ENV not in str(issue)
    monkeypatch.setenv(AUTOLOAD_ENV, "1")
    [issue] = validate(tree("t", P.Wiggle()), registry)
    assert str(issue).endswith(
        f"unknown node type 'Wiggle' ({AUTOLOAD_ENV} is set: only the stock primitives are loaded)"
    )


def test_timeline_is_in_time_order_parents_first(registry):
    # At t=0 ForceSuccess and Fails end within the tick in which their parent starts: their
    # entries were recorded before the parent's.
    spec = tree(
        "t",
        retry(
            sequence(force_success(P.Fails()), P.PushFor(duration_s=0.01), memory=True), attempts=1
        ),
    )
    built = build(spec, registry, make_fake_context())
    result = Runner(
        built, goal_pose=FakePose(), level=1, config=RunnerConfig(duration_s=0.03)
    ).run()
    order = [(e.start_s, e.path) for e in result.timeline]
    assert order[:5] == [
        (0.0, "t"),
        (0.0, "t/Sequence"),
        (0.0, "t/Sequence/ForceSuccess"),
        (0.0, "t/Sequence/ForceSuccess/Fails"),
        (0.0, "t/Sequence/PushFor"),
    ]
    starts = [e.start_s for e in result.timeline]
    assert starts == sorted(starts)
    assert [e["path"] for e in result.to_dict()["timeline"]] == [p for _, p in order]


def test_annotated_text_shows_types_non_default_params_and_a_legend(registry):
    spec = tree(
        "t",
        retry(subtree("inner", name="the inner tree"), attempts=2, name="again"),
        subtrees={
            "inner": sequence(
                P.PushFor(duration_s=0.5, force_n=0.3), P.Fails(name="blocked"), memory=False
            )
        },
    )
    text = annotated_text(build(spec, registry))
    assert text.splitlines() == [
        "-^- again (Retry, attempts=2)",
        "    -^- the inner tree (Subtree, ref=inner)",
        "        [-] Sequence (memory=false)",
        "            --> PushFor (duration_s=0.5)",  # force_n=0.3 is the default
        "            --> blocked (Fails)",
        legend(),
    ]
    assert "{-} Sequence, memory: true" in legend() and "[o] Selector, memory: false" in legend()
