"""Stock primitives on the real simulator (headless, short episodes): Grasp, Rotate45, Reposition.

Each case runs a small tree from ``tests/primitives/trees/`` through
:func:`bt_manip.episodes.episode.run_episode`
(platform with the delayed, noisy 10 Hz camera; the primitives see only that). The checks use the
TRUE object pose the runner records per step (``object_position`` / ``object_orientation``, the
pose after each 1 ms step) and the node timeline.

* Grasp: five initial poses from a formula, not picked by hand: the arena centre and four points
  7 cm out at azimuths 90, 162, 234 and 306 deg (72 deg apart, starting at 18 + 72), with yaws
  20 + 36 k deg (k = 0..4). Grasp must succeed, the true cuboid must stay put while it closes
  (< 3 mm, < 3 deg) and every fingertip must touch the true cuboid at the end.
* Rotate45: goals whose long-axis yaw is 80 deg from the cuboid's, so the full 45 deg turn is
  asked; the true long axis must turn by 45 +- 5 deg in the asked direction, then lie still on
  the table after the release. In one more case (centre, yaw 10 deg, +80 deg) no three-finger
  grasp passes the planner's link-clearance check at both ends of a 45 deg turn (at the
  centre, a +45 deg turn has no grasp for 9 of 18 yaws 10 deg apart, a -45 deg one for 6);
  Grasp(purpose: rotate) then plans the next smaller turn, 2/3 of 45 = 30 deg, and hands it to
  Rotate45 (``planned_turn_rad``): that case expects 30 +- 5 deg.
* Reposition: grasp at (-2, 3) cm, carry to the mid-air goal (0.03, -0.02, 0.07) m at level 3 and
  hold; the true centre must be within 1 cm of the goal for the whole last second.

Wall time: about 2 s per episode on the 2-core machine when quiet (the file: about 20 s).
``pytest -s`` prints each case's measured numbers.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from py_trees.blackboard import Blackboard

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.robot import EFFECTIVE_TIP_RADIUS_M, TIME_STEP_S
from bt_manip.control.rotations import axis_angle_quaternion
from bt_manip.episodes.episode import run_episode
from bt_manip.framework.events import TimelineEntry
from bt_manip.framework.runner import EpisodeResult
from bt_manip.manipulation import InlinePlanning
from bt_manip.task import cuboid
from bt_manip.task import goals as task

TREES = Path(__file__).parent / "trees"
SEED = 0

CENTRE_GOAL = task.Goal(2, task.Pose(np.array([0.0, 0.0, 0.06]), np.array([0.0, 0.0, 0.0, 1.0])))
"""Level-2 goal; Grasp(purpose: carry) checks that its grasp also reaches it."""

GRASP_EPISODE_S = 1.6
GRASP_MAX_SHIFT_MM = 3.0
GRASP_MAX_TURN_DEG = 3.0
CONTACT_TOLERANCE_MM = 2.0

ROTATE_EPISODE_S = 3.2
ROTATE_GOAL_ERROR_DEG = 80.0
TURN_DEG = 45.0
TURN_TOLERANCE_DEG = 5.0
SETTLED_WINDOW_S = 0.2

REPOSITION_GOAL = np.array([0.03, -0.02, 0.07])
REPOSITION_EPISODE_S = 5.0
REPOSITION_HOLD_WINDOW_S = 1.0
REPOSITION_TOLERANCE_M = 0.01


# --------------------------------------------------------------------------- helpers


def _lying_pose(x: float, y: float, yaw_deg: float) -> task.Pose:
    """Cuboid lying flat at (x, y) [m] with its object frame turned by ``yaw_deg`` about z."""
    return task.Pose(
        position=np.array([x, y, cuboid.RESTING_HEIGHT_M]),
        orientation=axis_angle_quaternion([0.0, 0.0, 1.0], math.radians(yaw_deg)),
    )


def _run(
    tmp_path: Path,
    tree: str,
    goal: task.Goal,
    initial: task.Pose,
    duration_s: float,
    step_hooks: tuple[Callable[[int, float], None], ...] = (),
) -> EpisodeResult:
    """Write goal / initial-pose files; run ``tests/primitives/trees/<tree>.yaml`` (simulator)."""
    goal_file, init_file = tmp_path / "goal.json", tmp_path / "init.json"
    task.write_goal_file(goal_file, goal)
    task.write_pose_file(init_file, initial)
    result = run_episode(
        goal_file=goal_file,
        init_file=init_file,
        seed=SEED,
        duration_s=duration_s,
        tree=TREES / f"{tree}.yaml",
        step_hooks=step_hooks,
    )
    assert result.ok, result.error
    assert len(result.object_position) == result.steps == round(duration_s / TIME_STEP_S)
    return result


def _entry(result: EpisodeResult, node: str) -> TimelineEntry:
    """The (single) timeline entry of the node whose path ends with ``node``."""
    entries = [e for e in result.timeline if e.path == node or e.path.endswith(f"/{node}")]
    assert len(entries) == 1, f"{node}: expected one run, got {result.timeline}"
    return entries[0]


def _timeline_text(result: EpisodeResult) -> str:
    return "; ".join(
        f"{e.path} {e.status} [{e.start_s:.3f}-{e.end_s}] {e.reason or ''} {e.message}"
        for e in result.timeline
    )


def _step_index(t: float) -> int:
    """Index of the recorded true pose at simulation time ``t`` [s] (pose after step i: t=i+1)."""
    return max(0, round(t / TIME_STEP_S) - 1)


def _long_axis_yaw_deg(orientation: np.ndarray) -> float:
    """World yaw of the long axis' table projection [deg]."""
    return math.degrees(cuboid.yaw_of_long_axis(np.asarray(orientation)))


def _wrap_deg(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


def _tip_surface_gaps_mm(
    kinematics: TriFingerKinematics, joints: np.ndarray, position: np.ndarray, orientation
) -> np.ndarray:
    """(3,) distance from each tip sphere's surface to the true cuboid's surface [mm].

    Signed distance of each tip centre to the box (negative inside) minus the effective tip
    radius: 0 when touching, > 0 for a gap, < 0 for penetration.
    """
    tips = kinematics.tip_positions(joints)
    distance = cuboid.surface_distance(tips, position, orientation)
    return (distance - EFFECTIVE_TIP_RADIUS_M) * 1e3


@pytest.fixture(scope="module")
def kinematics() -> TriFingerKinematics:
    return TriFingerKinematics()


# --------------------------------------------------------------------------- Grasp


def _grasp_poses() -> list:
    cases = []
    for k in range(5):
        radius = 0.0 if k == 0 else 0.07
        azimuth = math.radians(72.0 * k + 18.0)
        x, y, yaw = radius * math.cos(azimuth), radius * math.sin(azimuth), 20.0 + 36.0 * k
        cases.append(
            pytest.param((x, y, yaw), id=f"x{x * 100:+.1f}cm_y{y * 100:+.1f}cm_yaw{yaw:.0f}")
        )
    return cases


@pytest.mark.parametrize("case", _grasp_poses())
def test_grasp_succeeds_without_moving_the_cuboid(
    tmp_path: Path, kinematics: TriFingerKinematics, case: tuple[float, float, float]
) -> None:
    result = _run(tmp_path, "grasp_only", CENTRE_GOAL, _lying_pose(*case), GRASP_EPISODE_S)
    timeline = _timeline_text(result)
    grasp = _entry(result, "grasp_only")
    assert grasp.status == "SUCCESS", timeline
    assert grasp.end_s is not None

    end = _step_index(grasp.end_s)
    positions = result.object_position[: end + 1]
    shift_mm = float(np.linalg.norm(positions - positions[0], axis=1).max() * 1e3)
    yaws = [_long_axis_yaw_deg(q) for q in result.object_orientation[: end + 1]]
    turn_deg = max(abs(_wrap_deg(yaw - yaws[0])) for yaw in yaws)
    gaps_mm = _tip_surface_gaps_mm(
        kinematics,
        result.joint_position[end],
        result.object_position[end],
        result.object_orientation[end],
    )
    print(
        f"grasp done at {grasp.end_s:.3f} s ({grasp.message}); true cuboid moved at most "
        f"{shift_mm:.2f} mm, {turn_deg:.2f} deg; tip-to-surface gaps "
        f"{np.round(gaps_mm, 2).tolist()} mm; wall {result.wall_time_s:.1f} s"
    )
    assert shift_mm < GRASP_MAX_SHIFT_MM, timeline
    assert turn_deg < GRASP_MAX_TURN_DEG, timeline
    assert np.all(np.abs(gaps_mm) < CONTACT_TOLERANCE_MM), gaps_mm


def _count_planning_jobs(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The names of the planning jobs submitted from now on (stepped mode), in order."""
    jobs: list[str] = []
    submit = InlinePlanning.submit

    def counted_submit(self, job, *args):  # noqa: ANN001, ANN202
        jobs.append(job.__name__)
        return submit(self, job, *args)

    monkeypatch.setattr(InlinePlanning, "submit", counted_submit)
    return jobs


def test_a_grasp_after_grasp_reachable_takes_its_plan_without_searching_again(
    tmp_path: Path, kinematics: TriFingerKinematics, monkeypatch: pytest.MonkeyPatch
) -> None:
    """GraspReachable plans the carry (one job, ``check_carry``); the Grasp right after it, asked
    the same question about the same pose, takes that plan: no second search, and the grasp
    closes on the same points at the same time as a Grasp that searched itself."""
    initial = _lying_pose(0.0, 0.0, 20.0)
    (tmp_path / "alone").mkdir()
    alone_run = _run(tmp_path / "alone", "grasp_only", CENTRE_GOAL, initial, GRASP_EPISODE_S)
    alone = _entry(alone_run, "grasp_only")

    jobs = _count_planning_jobs(monkeypatch)
    (tmp_path / "checked").mkdir()
    checked_run = _run(
        tmp_path / "checked", "reachable_then_grasp", CENTRE_GOAL, initial, GRASP_EPISODE_S
    )
    checked = _entry(checked_run, "grasp_only")
    assert alone.status == checked.status == "SUCCESS", _timeline_text(checked_run)
    assert jobs == ["check_carry"]
    assert checked.end_s == alone.end_s
    end = _step_index(alone.end_s)
    gap = np.abs(
        kinematics.tip_positions(checked_run.joint_position[end])
        - kinematics.tip_positions(alone_run.joint_position[end])
    ).max()
    assert gap < 1e-3, gap


def _grasp_at_the_centre(tmp_path: Path, tree: str) -> EpisodeResult:
    """A grasp episode of ``tree`` for the cuboid at the centre, turned 20 deg, goal CENTRE_GOAL."""
    return _run(tmp_path, tree, CENTRE_GOAL, _lying_pose(0.0, 0.0, 20.0), GRASP_EPISODE_S)


def test_the_same_check_twice_in_one_tick_searches_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The level-4 tree asks GraspReachable the same question up to three times in one tick;
    the second asks exactly what the first's ``reachable_carry`` answers (the same estimate and
    joint positions) and takes it: one search for both checks and the Grasp."""
    jobs = _count_planning_jobs(monkeypatch)
    result = _grasp_at_the_centre(tmp_path, "reachable_twice_then_grasp")
    timeline = _timeline_text(result)
    first, second = _entry(result, "first check"), _entry(result, "second check")
    assert first.status == second.status == "SUCCESS", timeline
    assert first.end_s == second.start_s == second.end_s, timeline  # the same tick
    assert _entry(result, "grasp_only").status == "SUCCESS", timeline
    assert jobs == ["check_carry"], jobs


def test_a_check_of_another_geometry_is_left_for_the_grasp_that_has_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A tree's wider fallback (level 4's "Grasp wide"): GraspReachable plans with the pair
    3 cm out; the 2 cm Grasp after it cannot take that plan and searches itself, then gives up;
    the 3 cm Grasp takes the plan (no third search) and grasps."""
    jobs = _count_planning_jobs(monkeypatch)
    result = _grasp_at_the_centre(tmp_path, "reachable_wide_then_grasps")
    timeline = _timeline_text(result)
    assert _entry(result, "narrow").reason == "timeout", timeline
    assert _entry(result, "grasp_only").status == "SUCCESS", timeline
    assert jobs == ["check_carry", "search_grasp"], jobs


PLANNING_DELAY_TICKS = 100
"""Polls a slowed grasp search answers "not done" before it answers (test below): 0.4 s, longer
than the tips' rise."""
RISE_FROM_3_CM_S = 0.1
"""Less than the tips take to rise from 3 cm to the approach height (6 cm) at Grasp's default
speed limits [s]."""


def test_a_grasp_still_planning_rises_and_grasps_the_same_once_the_answer_comes(
    tmp_path: Path, kinematics: TriFingerKinematics, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What real time does to a Grasp (the search in the planning process), made deterministic:
    the second grasp's search (after a Rotate45 left the tips low beside the cuboid) answers
    "not done" to its first polls. The node stays RUNNING while the tips rise straight up (the
    approach's first move), and the same grasp follows, later, but by less than the delay: the
    rise was done during the search."""
    initial = _lying_pose(0.0, 0.0, 0.0)
    duration = 6.0
    (tmp_path / "prompt").mkdir()
    prompt_run = _run(tmp_path / "prompt", "turn_then_grasp", CENTRE_GOAL, initial, duration)
    prompt = _entry(prompt_run, "regrasp")

    submit = InlinePlanning.submit
    submitted = itertools.count()

    def slow_submit(self, job, *args):  # noqa: ANN001, ANN202
        ticket = submit(self, job, *args)
        if next(submitted) == 0:  # the first grasp's search answers at once
            return ticket
        answered = ticket.done
        polls = iter(range(PLANNING_DELAY_TICKS))
        ticket.done = lambda: next(polls, None) is None and answered()
        return ticket

    monkeypatch.setattr(InlinePlanning, "submit", slow_submit)
    (tmp_path / "slow").mkdir()
    slow_run = _run(tmp_path / "slow", "turn_then_grasp", CENTRE_GOAL, initial, duration)
    slow = _entry(slow_run, "regrasp")
    assert prompt.status == slow.status == "SUCCESS", _timeline_text(slow_run)
    assert slow.start_s == prompt.start_s
    delay_s = PLANNING_DELAY_TICKS * 0.004  # polled once per tick (250 Hz), first in the submit's
    print(
        f"regrasp from {prompt.start_s:.3f} s: done at {prompt.end_s:.3f} s in place, "
        f"{slow.end_s:.3f} s slowed by {delay_s:.3f} s"
    )
    assert prompt.end_s < slow.end_s < prompt.end_s + delay_s - RISE_FROM_3_CM_S

    planning = slice(_step_index(slow.start_s), _step_index(slow.start_s + delay_s))
    tips = np.array([kinematics.tip_positions(q) for q in slow_run.joint_position[planning]])
    assert np.abs(tips[:, :, :2] - tips[0, :, :2]).max() < 1e-3  # straight up while searching
    assert (tips[-1, :, 2] - tips[0, :, 2]).min() > 0.01

    def tips_at(run: EpisodeResult, time_s: float) -> np.ndarray:
        return kinematics.tip_positions(run.joint_position[_step_index(time_s)])

    # The same grasp: the tips close on the same points.
    gap = np.abs(tips_at(slow_run, slow.end_s) - tips_at(prompt_run, prompt.end_s)).max()
    assert gap < 1e-3, gap


# --------------------------------------------------------------------------- Rotate45


@pytest.mark.parametrize(
    ("case", "turn_deg"),
    [
        pytest.param((0.0, 0.0, 0.0), +TURN_DEG, id="centre_yaw0_turn+45"),
        pytest.param((0.0, 0.0, 30.0), -TURN_DEG, id="centre_yaw30_turn-45"),
        pytest.param((-0.04, 0.03, 145.0), +TURN_DEG, id="x-4cm_y+3cm_yaw145_turn+45"),
        # No grasp allows the full turn here; Grasp plans 2/3 of it (see the module docstring).
        pytest.param((0.0, 0.0, 10.0), +TURN_DEG * 2.0 / 3.0, id="centre_yaw10_turn+30"),
    ],
)
def test_rotate45_turns_the_long_axis_towards_the_goal(
    tmp_path: Path, case: tuple[float, float, float], turn_deg: float
) -> None:
    direction = math.copysign(1.0, turn_deg)
    initial = _lying_pose(*case)
    start_yaw = _long_axis_yaw_deg(initial.orientation)
    # Goal: long axis horizontal, ROTATE_GOAL_ERROR_DEG from the cuboid's (in ``direction``).
    goal_orientation = axis_angle_quaternion(
        [0.0, 0.0, 1.0], math.radians(case[2] + direction * ROTATE_GOAL_ERROR_DEG)
    )
    goal = task.Goal(4, task.Pose(np.array([0.0, 0.0, 0.05]), goal_orientation))
    result = _run(tmp_path, "grasp_rotate45", goal, initial, ROTATE_EPISODE_S)
    timeline = _timeline_text(result)
    assert _entry(result, "Grasp").status == "SUCCESS", timeline
    rotate = _entry(result, "Rotate45")
    assert rotate.status == "SUCCESS", timeline
    assert rotate.end_s is not None
    assert rotate.end_s <= ROTATE_EPISODE_S - SETTLED_WINDOW_S, timeline

    orientations = result.object_orientation
    first_yaw = _long_axis_yaw_deg(orientations[0])
    final_yaw = _long_axis_yaw_deg(orientations[-1])
    turned_deg = _wrap_deg(final_yaw - first_yaw)
    window = orientations[-round(SETTLED_WINDOW_S / TIME_STEP_S) :]
    wobble_deg = max(abs(_wrap_deg(_long_axis_yaw_deg(q) - final_yaw)) for q in window)
    tilt = float(abs(cuboid.long_axis(orientations[-1])[2]))
    height_mm = float(result.object_position[-1, 2] * 1e3)
    shift_mm = float(np.linalg.norm(result.object_position[-1, :2] - initial.position[:2]) * 1e3)
    print(
        f"long-axis yaw {first_yaw:.2f} -> {final_yaw:.2f} deg: turned {turned_deg:+.2f} deg "
        f"(expected {turn_deg:+.0f}); released at {rotate.end_s:.3f} s; last "
        f"{SETTLED_WINDOW_S:.1f} s wobble {wobble_deg:.3f} deg; centre moved {shift_mm:.2f} mm, "
        f"height {height_mm:.2f} mm, long-axis z {tilt:.4f}; wall {result.wall_time_s:.1f} s"
    )
    assert abs(first_yaw - start_yaw) < 0.5
    assert abs(turned_deg - turn_deg) <= TURN_TOLERANCE_DEG, timeline
    # Released and lying flat on the table again, at rest.
    assert wobble_deg < 0.5
    assert tilt < 0.05
    assert abs(height_mm - cuboid.RESTING_HEIGHT_M * 1e3) < 2.0


# --------------------------------------------------------------------------- Reposition


def test_reposition_holds_a_grasped_cuboid_at_a_mid_air_goal(tmp_path: Path) -> None:
    goal = task.Goal(3, task.Pose(REPOSITION_GOAL, np.array([0.0, 0.0, 0.0, 1.0])))
    initial = _lying_pose(-0.02, 0.03, 30.0)
    reached: list[tuple[int, Any]] = []  # (step, reached_targets) each time the value changes

    def watch_reached_targets(step: int, _t: float) -> None:
        values = [v for k, v in Blackboard.storage.items() if k.endswith("/reached_targets")]
        if values and (not reached or values[0] is not reached[-1][1]):
            reached.append((step, values[0]))

    result = _run(
        tmp_path,
        "grasp_reposition_hold",
        goal,
        initial,
        REPOSITION_EPISODE_S,
        step_hooks=(watch_reached_targets,),
    )
    timeline = _timeline_text(result)
    grasp = _entry(result, "Grasp")
    assert grasp.status == "SUCCESS", timeline
    reposition = _entry(result, "Reposition")
    assert reposition.status == "RUNNING", timeline  # still holding, no drop or failure
    # Holding, it lists the target once, when the cuboid got there (HoldableGoal keeps such a
    # carry goal in a later cycle).
    assert len(reached) == 1, reached
    step, targets = reached[0]
    assert len(targets) == 1
    np.testing.assert_allclose(targets[0], REPOSITION_GOAL)
    assert np.linalg.norm(result.object_position[step] - REPOSITION_GOAL) < REPOSITION_TOLERANCE_M

    errors_m = np.linalg.norm(result.object_position - REPOSITION_GOAL, axis=1)
    window = errors_m[-round(REPOSITION_HOLD_WINDOW_S / TIME_STEP_S) :]
    within = np.flatnonzero(errors_m < REPOSITION_TOLERANCE_M)
    final_offset_mm = (result.object_position[-1] - REPOSITION_GOAL) * 1e3
    print(
        f"grasped at {grasp.end_s:.3f} s; first within 1 cm at "
        f"{(within[0] + 1) * TIME_STEP_S if within.size else float('nan'):.3f} s; reached "
        f"(reached_targets) at {(step + 1) * TIME_STEP_S:.3f} s; last "
        f"{REPOSITION_HOLD_WINDOW_S:.1f} s: max error {window.max() * 1e3:.2f} mm; final error "
        f"{errors_m[-1] * 1e3:.2f} mm (dx, dy, dz = {np.round(final_offset_mm, 2).tolist()} mm); "
        f"highest {result.object_position[:, 2].max() * 1e3:.1f} mm; "
        f"wall {result.wall_time_s:.1f} s"
    )
    assert window.max() < REPOSITION_TOLERANCE_M, timeline
