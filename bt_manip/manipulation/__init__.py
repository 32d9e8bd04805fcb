"""The manipulation API: what primitives (stock and plugin) use to grasp and move the cuboid.

Import from here; the submodules are the implementation's layout.

* The held grasp, the value of the blackboard key ``grasp``: :class:`GraspState`; judging it:
  :func:`grasp_miss`, :func:`drop_message`, the stale-estimate rule :func:`estimate_is_stale`
  (:data:`STALE_ESTIMATE_S`).
* Moving a grasped object: :class:`HeldObjectCommand` (``follow(path)``, ``correct(...)``) along
  an :class:`~bt_manip.control.motion.ObjectPath`.
* Planning: :func:`plan_carry` (a grasp that reaches a whole carry) returning a
  :class:`CarryPlan`; :func:`check_carry`, the same as a job whose :class:`CarryCheck` a later
  search can reuse; :func:`carry_waypoints`, :func:`carry_orientations`,
  :func:`staging_candidates`; where to carry when the goal itself cannot be held:
  :func:`nearest_holdable_goal` (a :class:`CarryGoal`; the poses near the goal it tries first:
  :class:`NearGoal`); the grasp geometry :class:`PinchGrasp`,
  :class:`GraspPlanner`, :class:`GraspConfig`.
* Poses: :func:`resting_pose`, :func:`yaw_error`, :func:`turned_pose`,
  :func:`aligned_orientation`, :func:`wrap_angle`.
* Single-finger reach: :func:`pick_finger` (least joint travel by IK), :func:`inward_progress`.
* Shared collaborators from the run context: :func:`grasp_planner`, :func:`force_allocator`.
* Planning beside the control loop: :func:`submit_plan` runs a search ``job(planner, *args)``
  on the run's :func:`planning_service` (:class:`InlinePlanning` in stepped mode,
  :class:`ProcessPlanning` in real time) and returns a :class:`PlanTicket` to poll
  (:func:`cancel_plan` when the node stops waiting).

Frames: world frame, metres, radians, newtons; quaternions xyzw; the cuboid's long axis is its
object y. ``docs/writing_primitives.md`` walks through a primitive written with this API.
"""

from bt_manip.manipulation.carry import (
    TABLE_CLEARANCE_M,
    TILT_HEIGHT_M,
    CarryCheck,
    CarryPlan,
    carry_orientations,
    carry_waypoints,
    check_carry,
    plan_carry,
    staging_candidates,
)
from bt_manip.manipulation.carry_goal import (
    MAX_GOAL_SHIFT_M,
    CarryGoal,
    NearGoal,
    nearest_holdable_goal,
)
from bt_manip.manipulation.grasp_geometry import (
    GraspCandidate,
    GraspConfig,
    GraspPlanner,
    GraspSearchReport,
    PinchGrasp,
    parked_tip_position,
)
from bt_manip.manipulation.grasp_state import (
    DEFAULT_DROP_DISTANCE_M,
    STALE_ESTIMATE_S,
    GraspState,
    drop_message,
    estimate_is_stale,
    grasp_miss,
)
from bt_manip.manipulation.held_object import FeedbackGains, HeldObjectCommand, ObjectReference
from bt_manip.manipulation.planning import (
    PLANNING_KEY,
    InlinePlanning,
    PlanningError,
    PlanningService,
    PlanTicket,
    ProcessPlanning,
    cancel_plan,
    planning_service,
    submit_plan,
)
from bt_manip.manipulation.poses import (
    Pose,
    aligned_orientation,
    resting_pose,
    turned_pose,
    wrap_angle,
    yaw_error,
)
from bt_manip.manipulation.reach import inward_progress, pick_finger
from bt_manip.manipulation.shared import force_allocator, grasp_planner

__all__ = [
    "DEFAULT_DROP_DISTANCE_M",
    "MAX_GOAL_SHIFT_M",
    "PLANNING_KEY",
    "STALE_ESTIMATE_S",
    "TABLE_CLEARANCE_M",
    "TILT_HEIGHT_M",
    "CarryCheck",
    "CarryGoal",
    "CarryPlan",
    "FeedbackGains",
    "GraspCandidate",
    "GraspConfig",
    "GraspPlanner",
    "GraspSearchReport",
    "GraspState",
    "HeldObjectCommand",
    "InlinePlanning",
    "NearGoal",
    "ObjectReference",
    "PinchGrasp",
    "PlanTicket",
    "PlanningError",
    "PlanningService",
    "Pose",
    "ProcessPlanning",
    "aligned_orientation",
    "cancel_plan",
    "carry_orientations",
    "carry_waypoints",
    "check_carry",
    "drop_message",
    "estimate_is_stale",
    "force_allocator",
    "grasp_miss",
    "grasp_planner",
    "inward_progress",
    "nearest_holdable_goal",
    "parked_tip_position",
    "pick_finger",
    "plan_carry",
    "planning_service",
    "resting_pose",
    "staging_candidates",
    "submit_plan",
    "turned_pose",
    "wrap_angle",
    "yaw_error",
]
