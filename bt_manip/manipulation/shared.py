"""Manipulation collaborators shared through the run context, created on first use.

The grasp planner and the contact-force QPs are expensive to build and keep warm-start state, so
every node of a tree uses the same ones: :func:`grasp_planner` and :func:`force_allocator` fetch
them from the :class:`~bt_manip.framework.context.Context` (building them the first time).
"""

from __future__ import annotations

from typing import Any

from bt_manip.control.forces import ContactForceAllocator
from bt_manip.manipulation.grasp_geometry import GraspPlanner

GRASP_PLANNER_KEY = "grasp_planner"
"""``context.extras`` key of the shared :class:`GraspPlanner`."""


def grasp_planner(context: Any) -> GraspPlanner:
    """The context's grasp planner (``context.extras["grasp_planner"]``), created on first use.

    Plan with your own geometry through ``grasp_planner(context).with_config(GraspConfig(...))``,
    which leaves the shared planner's configuration alone.
    """
    planner = context.extras.get(GRASP_PLANNER_KEY)
    if planner is None:
        planner = GraspPlanner(context.kinematics)
        context.extras[GRASP_PLANNER_KEY] = planner
    return planner


def force_allocator(context: Any, n_contacts: int = 3) -> ContactForceAllocator:
    """The context's contact-force QP for ``n_contacts`` contacts, created on first use.

    The three-contact one is ``context.force_allocator``; the others live in ``context.extras``
    and follow its configuration (the default when the context has none).
    """
    if context.force_allocator is None:
        context.force_allocator = ContactForceAllocator()
    if n_contacts == context.force_allocator.n_contacts:
        return context.force_allocator
    key = f"force_allocator_{n_contacts}"
    allocator = context.extras.get(key)
    if allocator is None:
        allocator = ContactForceAllocator(context.force_allocator.config, n_contacts=n_contacts)
        context.extras[key] = allocator
    return allocator
