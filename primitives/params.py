"""Parameters that several stock primitives share, declared once.

Plugin primitives may reuse them in their own manifests (``params=(*RELEASE_PARAMS, ...)``) so
that the same name means the same thing, with the same units and bounds, across a tree.
"""

from __future__ import annotations

from bt_manip.framework.manifest import Param
from bt_manip.manipulation.grasp_state import DEFAULT_DROP_DISTANCE_M

RELEASE_PARAMS = (
    Param(
        "release_distance_m",
        float,
        "tips back away from the faces this far",
        default=0.025,
        units="m",
        bounds=(0.005, 0.08),
    ),
    Param(
        "retreat_height_m",
        float,
        "tip height after the release",
        default=0.06,
        units="m",
        bounds=(0.02, 0.2),
    ),
)
"""Parameters of a release (:meth:`~bt_manip.manipulation.GraspState.release_trajectory`), shared
by Release and Rotate45."""

APPROACH_HEIGHT_PARAM = Param(
    "approach_height_m",
    float,
    "tip height while travelling over the cuboid",
    default=0.06,
    units="m",
    bounds=(0.03, 0.2),
)
"""Parameter of the primitives that bring a fingertip to the cuboid from above."""

PAIR_OFFSET_PARAM = Param(
    "pair_offset_m",
    float,
    "offset of the paired tips from the face centre along the long axis "
    "(GraspConfig.pair_offset_m)",
    default=0.02,
    units="m",
    bounds=(0.005, 0.035),
)
"""Parameter of the pinch grasp's geometry, shared by ``Grasp`` and ``GraspReachable`` (a check
is taken by a Grasp of the same geometry)."""

DROP_DISTANCE_PARAM = Param(
    "drop_distance_m",
    float,
    "estimate this far from the commanded pose counts as a drop",
    default=DEFAULT_DROP_DISTANCE_M,
    units="m",
    bounds=(0.005, 0.1),
)
"""Parameter of the drop check (:func:`~bt_manip.manipulation.drop_message`), shared by the
primitives that hold the cuboid."""
