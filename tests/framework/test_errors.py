"""Error formatting: excerpts of values and the caps on messages and node paths."""

from __future__ import annotations

from bt_manip.framework.errors import (
    MAX_EXCERPT_CHARS,
    MAX_MESSAGE_CHARS,
    MAX_NODE_PATH_CHARS,
    Issue,
    Place,
    excerpt,
    shorten,
)


def test_excerpt_of_small_values_is_their_repr():
    for value in ("Grasp", 3.5, -2, None, True, [1, 2], {"a": 1}, (1,), [], {}):
        assert excerpt(value) == repr(value)


def test_excerpt_of_an_expanded_alias_bomb_is_short_and_cheap():
    bomb: list = ["lol"] * 9
    for _ in range(8):
        bomb = [bomb] * 9  # 9^9 strings once expanded; repr() would need gigabytes
    text = excerpt(bomb)
    assert len(text) <= MAX_EXCERPT_CHARS and text.startswith("[[[...], [...], [...], [...], ...]")


def test_excerpt_cuts_long_strings_keys_and_integers():
    assert excerpt("x" * 10**6) == "'" + "x" * (MAX_EXCERPT_CHARS - 4) + "..."
    assert len(excerpt({"k" * 10**6: 1})) == MAX_EXCERPT_CHARS
    assert excerpt(10**4000) == "<integer of about 4000 digits>"
    assert excerpt({1, 2, 3, 4, 5}) == "{1, 2, 3, 4, ...}"
    assert shorten("abcdef", 5) == "ab..." and shorten("abc", 5) == "abc"


def test_issue_cuts_its_message_and_place_its_node_path():
    path = "t/" + "/".join(["Sequence"] * 1000) + "/Grasp"
    issue = Issue(Place("f.yaml", 3, path), "unknown node type " + "X" * 10**5, "a hint")
    text = str(issue)
    assert text.startswith("f.yaml:3 [t/Sequence/") and "/Sequence/Grasp]: unknown node" in text
    assert "Sequen...ce/Sequence" in text
    assert text.endswith("... (a hint)")
    assert len(text) <= len("f.yaml:3 []: ") + MAX_NODE_PATH_CHARS + MAX_MESSAGE_CHARS + 9
