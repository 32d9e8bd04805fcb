"""Blackboard conventions: per-tree namespaces and the keys the runner provides.

The blackboard carries task data only; collaborators live in the
:class:`~bt_manip.framework.context.Context`. Every built tree gets its own namespace (``/<tree>``
plus a
suffix when the same tree is built twice in a process), so two trees never share keys by accident
(py_trees' blackboard is process-global). Nodes register the keys their manifest declares, so
py_trees' blackboard views and ``render_dot_tree(with_blackboard_variables=True)`` show the flow.
"""

from __future__ import annotations

import itertools
import re

import py_trees

#: Keys the runner writes before the first tick, with their meaning.
RUNNER_KEYS: dict[str, str] = {
    "level": "task level 1..4 (int)",
    "goal_pose": "goal pose: .position (3,) world [m], .orientation (4,) xyzw",
    "object_pose": "latest object pose estimate: .position (3,) world [m], .orientation (4,) "
    "xyzw, .timestamp [s] of the camera frame it is based on",
    "last_failure": "the latest Failure of any node (reason, message, node_path, sim_time_s)",
}

_counter = itertools.count(1)


def new_namespace(tree_name: str) -> str:
    """A fresh namespace ``/<tree_name>`` (``/<tree_name>_<n>`` when already used)."""
    clean = re.sub(r"[^A-Za-z0-9_]", "_", tree_name) or "tree"
    namespace = f"/{clean}"
    storage = py_trees.blackboard.Blackboard.storage
    used = any(k.startswith(namespace + "/") for k in storage) or namespace in _claimed
    if used:
        namespace = f"/{clean}_{next(_counter)}"
    _claimed.add(namespace)
    return namespace


_claimed: set[str] = set()


def clear_namespace(namespace: str) -> None:
    """Remove every key under ``namespace`` (the runner calls this when an episode ends)."""
    storage = py_trees.blackboard.Blackboard.storage
    for key in [k for k in storage if k.startswith(namespace + "/")]:
        py_trees.blackboard.Blackboard.unset(key)
    _claimed.discard(namespace)
