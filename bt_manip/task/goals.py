"""The RRC 2020 Phase 3 task: goals, initial poses, score, and their files.

Sampling, validation and scoring reuse ``trifinger_simulation.tasks.move_cuboid``:

* :func:`sample_goal` calls ``move_cuboid.sample_goal`` with its module-level random source
  temporarily replaced by the caller's :class:`numpy.random.Generator`, so goals are reproducible
  from a seed and drawn exactly as the official code draws them.
* :func:`sample_initial_pose` draws xy as ``move_cuboid`` does (uniform in the disc of radius
  0.1526 m the cuboid's centre may occupy), then one of move_cuboid's base orientations that
  lays the cuboid on a *long* face, then a uniform yaw; z = 0.01 m. (``sample_goal(-1)`` would
  also stand the cuboid on an end face, 3 cm into the floor.)
* :func:`evaluate` is ``move_cuboid.evaluate_state``: levels 1-3 cost
  ``(|dxy| / 0.39 + |dz| / 0.10) / 2`` per step, level 4 averages that with
  ``angle(long axis goal, long axis actual) / pi``.

Files: a goal file is RRC's ``goal.json``,
``{"difficulty": N, "goal": {"position": [x, y, z], "orientation": [x, y, z, w]}}``; an initial
pose file is ``{"position": [...], "orientation": [...]}``. Bad files raise
:class:`TaskFileError` with a one-line message naming the file and the field. Files are bounded
before they are parsed: at most :data:`MAX_TASK_FILE_BYTES` are read and JSON nested deeper than
:data:`MAX_JSON_DEPTH` is refused before ``json.loads`` recurses; values are quoted as short
excerpts.

Frames and units: world frame, metres; quaternions xyzw (object to world); the cuboid's long axis
is its object y axis.
"""

from __future__ import annotations

import json
import math
import re
import reprlib
import threading
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation
from trifinger_simulation.tasks import move_cuboid

from bt_manip.task import cuboid
from bt_manip.validators import finite_vector, unit_quaternion

Pose = move_cuboid.Pose
"""Position (3,) [m] and orientation (4,) xyzw, world frame (``move_cuboid.Pose``)."""

LEVELS = (1, 2, 3, 4)
"""The difficulty levels of the task."""
EPISODE_STEPS = move_cuboid.episode_length
"""Steps in one episode: 120 000 at 1 kHz (2 minutes)."""
ARENA_RADIUS_M = move_cuboid._ARENA_RADIUS
"""Radius of the arena wall [m]."""
MAX_CENTRE_DISTANCE_M = move_cuboid._max_cube_com_distance_to_center
"""Largest horizontal distance of the cuboid centre from the arena centre, 0.1526 m."""
MIN_GOAL_HEIGHT_M = move_cuboid._min_height
"""Lowest valid goal height, 0.01 m: the cuboid lying on a long face
(:data:`bt_manip.task.cuboid.RESTING_HEIGHT_M`)."""
MAX_GOAL_HEIGHT_M = move_cuboid._max_height
"""Highest valid goal height, 0.10 m."""
CORNER_TOLERANCE_M = 1e-4
"""How far a corner of an *initial* pose may sink below the table (simulation settles it) [m]."""

_LYING_BASE_ORIENTATIONS = tuple(
    rotation
    for rotation in move_cuboid._base_orientations
    if abs(rotation.apply(cuboid.LONG_AXIS_OBJECT)[2]) < 1e-9
)
"""move_cuboid's face-up orientations that keep the long axis horizontal (4 of 6)."""

_sampling_lock = threading.Lock()

MAX_TASK_FILE_BYTES = 64 * 1024
"""Largest goal or initial-pose file read [bytes] (64 KiB; a goal.json is about 100 bytes)."""
MAX_JSON_DEPTH = 16
"""Deepest nesting of JSON objects and arrays in a goal or pose file [levels]; goal.json uses 2."""

_JSON_STRING_OR_BRACKET = re.compile(r'"(?:[^"\\]|\\.)*"?|[\[\]{}]')
"""A JSON string (possibly unterminated, skipped whole) or one bracket."""

_excerpts = reprlib.Repr()
_excerpts.maxlevel, _excerpts.maxlist, _excerpts.maxdict = 2, 4, 4
_excerpts.maxstring = _excerpts.maxother = _excerpts.maxlong = 40


class TaskFileError(ValueError):
    """A goal or initial-pose file that cannot be used; the message names file and field."""


@dataclass(frozen=True, eq=False)
class Goal:
    """A task goal.

    Attributes:
        level: Difficulty level, 1..4 (the ``difficulty`` of goal.json).
        pose: Goal pose, world frame. Its orientation is scored at level 4 only (and there only
            the direction of the long axis); lower levels carry ``[0, 0, 0, 1]``.
    """

    level: int
    pose: Pose

    def __post_init__(self) -> None:
        _check_level(self.level)
        position = finite_vector(self.pose.position, 3, "Goal.pose.position")
        orientation = unit_quaternion(self.pose.orientation, "Goal.pose.orientation")
        object.__setattr__(self, "pose", Pose(position=position, orientation=orientation))

    def to_dict(self) -> dict[str, Any]:
        """The goal.json mapping: ``{"difficulty": N, "goal": {"position", "orientation"}}``."""
        return {"difficulty": self.level, "goal": pose_to_dict(self.pose)}


def _check_level(level: object) -> int:
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or level not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
    return int(level)


def _check_rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


# --------------------------------------------------------------------------- sampling


def sample_goal(level: int, rng: np.random.Generator) -> Goal:
    """Draw a goal of ``level`` exactly as ``move_cuboid.sample_goal`` does, from ``rng``.

    Args:
        level: 1..4.
        rng: Source of randomness; the same generator state gives the same goal.
    """
    level = _check_level(level)
    rng = _check_rng(rng)
    with _sampling_lock:
        official_random = move_cuboid.random
        move_cuboid.random = rng
        try:
            pose = move_cuboid.sample_goal(level)
        finally:
            move_cuboid.random = official_random
    return Goal(level=level, pose=pose)


def sample_initial_pose(rng: np.random.Generator) -> Pose:
    """Draw an initial pose: lying on a long face, uniform xy in the arena disc, uniform yaw.

    The xy distribution is move_cuboid's (via a level-1 goal draw); the face down is chosen
    uniformly among the four long faces; z = 0.01 m.
    """
    rng = _check_rng(rng)
    position = np.array(sample_goal(1, rng).pose.position, dtype=float)
    position[2] = cuboid.RESTING_HEIGHT_M
    base = _LYING_BASE_ORIENTATIONS[int(rng.integers(len(_LYING_BASE_ORIENTATIONS)))]
    yaw = Rotation.from_euler("z", rng.uniform(0.0, 2.0 * np.pi))
    return Pose(position=position, orientation=(yaw * base).as_quat())


# --------------------------------------------------------------------------- score


def evaluate(goal: Goal | Pose, pose: Pose, level: int | None = None) -> float:
    """Cost of ``pose`` for one step (``move_cuboid.evaluate_state``); lower is better, 0 at goal.

    Args:
        goal: A :class:`Goal`, or a goal pose together with ``level``.
        pose: Actual cuboid pose, world frame.
        level: Required when ``goal`` is a bare pose; must match ``goal.level`` otherwise.
    """
    if isinstance(goal, Goal):
        if level is not None and _check_level(level) != goal.level:
            raise ValueError(f"level {level} contradicts goal.level {goal.level}")
        level, goal_pose = goal.level, goal.pose
    else:
        if level is None:
            raise ValueError("level is required when goal is a bare pose")
        level, goal_pose = _check_level(level), goal
    return float(move_cuboid.evaluate_state(goal_pose, pose, level))


def long_axis(orientation: ArrayLike) -> NDArray[np.float64]:
    """(3,) unit world-frame direction of the cuboid's long axis (object y) for xyzw."""
    return cuboid.long_axis(unit_quaternion(orientation, "orientation"))


def long_axis_angle_error(goal_orientation: ArrayLike, orientation: ArrayLike) -> float:
    """Angle between goal and actual long axes [rad], in [0, pi], as level 4 scores it.

    Rotation about the long axis is free; an end-to-end flip costs the full pi.
    """
    dot = float(np.dot(long_axis(goal_orientation), long_axis(orientation)))
    return math.acos(min(1.0, max(-1.0, round(dot, 10))))


# --------------------------------------------------------------------------- files


def pose_to_dict(pose: Pose) -> dict[str, list[float]]:
    """``{"position": [x, y, z], "orientation": [x, y, z, w]}`` with plain floats."""
    return {
        "position": [float(value) for value in np.asarray(pose.position).reshape(-1)],
        "orientation": [float(value) for value in np.asarray(pose.orientation).reshape(-1)],
    }


def write_goal_file(path: str | PathLike[str], goal: Goal) -> None:
    """Write ``goal`` as RRC goal.json."""
    if not isinstance(goal, Goal):
        raise TypeError(f"goal must be a Goal, got {type(goal).__name__}")
    Path(path).write_text(json.dumps(goal.to_dict()) + "\n")


def write_pose_file(path: str | PathLike[str], pose: Pose) -> None:
    """Write ``pose`` as an initial pose file ``{"position": [...], "orientation": [...]}``."""
    Path(path).write_text(json.dumps(pose_to_dict(pose)) + "\n")


def read_goal_file(path: str | PathLike[str]) -> Goal:
    """Read and validate an RRC goal.json.

    Raises:
        TaskFileError: unreadable or truncated JSON, missing or unknown ``difficulty``, bad
            ``goal.position`` / ``goal.orientation`` (length, NaN, zero quaternion), or a goal
            that ``move_cuboid.validate_goal`` rejects (outside the arena, below or above the
            allowed heights, a corner in the table).
    """
    data = _load_json_object(path)
    return goal_from_dict(data, source=str(path))


def read_pose_file(path: str | PathLike[str]) -> Pose:
    """Read and validate an initial pose file.

    Raises:
        TaskFileError: bad JSON, bad ``position`` / ``orientation``, centre outside the arena
            disc, or a corner below the table (e.g. standing on an end face at z = 0.01).
    """
    data = _load_json_object(path)
    return initial_pose_from_dict(data, source=str(path))


def goal_from_dict(data: object, source: str = "<goal>") -> Goal:
    """Validate a goal.json mapping; ``source`` names it in error messages."""
    if not isinstance(data, dict):
        raise TaskFileError(f"{source}: expected a JSON object, got {type(data).__name__}")
    if "difficulty" not in data:
        raise TaskFileError(f"{source}: missing field 'difficulty'")
    level = data["difficulty"]
    if isinstance(level, bool) or not isinstance(level, int) or level not in LEVELS:
        raise TaskFileError(
            f"{source}: field 'difficulty' must be one of {list(LEVELS)}, got "
            f"{_excerpts.repr(level)}"
        )
    if "goal" not in data:
        raise TaskFileError(f"{source}: missing field 'goal'")
    pose = _pose_from_dict(data["goal"], source, prefix="goal.")
    try:
        move_cuboid.validate_goal(pose)
    except move_cuboid.InvalidGoalError as error:
        field = "goal" if "corner" in str(error) else "goal.position"
        raise TaskFileError(
            f"{source}: field '{field}' is not a valid goal: {error} "
            f"(position {pose.position.tolist()})"
        ) from None
    return Goal(level=level, pose=pose)


def initial_pose_from_dict(data: object, source: str = "<initial pose>") -> Pose:
    """Validate an initial-pose mapping; ``source`` names it in error messages."""
    pose = _pose_from_dict(data, source, prefix="")
    distance = float(np.linalg.norm(pose.position[:2]))
    if distance > MAX_CENTRE_DISTANCE_M:
        raise TaskFileError(
            f"{source}: field 'position' is outside the arena: centre {distance:.4f} m from the "
            f"middle, at most {MAX_CENTRE_DISTANCE_M:.4f} m allowed"
        )
    lowest_corner = float(move_cuboid.get_cube_corner_positions(pose)[:, 2].min())
    if lowest_corner < -CORNER_TOLERANCE_M:
        raise TaskFileError(
            f"{source}: fields 'position'/'orientation' put a corner "
            f"{-lowest_corner * 1000:.1f} mm below the table"
        )
    return pose


def _load_json_object(path: str | PathLike[str]) -> object:
    """Read the JSON value of ``path``, bounded in size and depth; TaskFileError otherwise."""
    try:
        with Path(path).open("rb") as stream:
            data = stream.read(MAX_TASK_FILE_BYTES + 1)  # never more, whatever the file is
    except OSError as error:
        raise TaskFileError(f"{path}: cannot read file: {error.strerror}") from None
    if len(data) > MAX_TASK_FILE_BYTES:
        raise TaskFileError(
            f"{path}: file larger than {MAX_TASK_FILE_BYTES // 1024} KiB "
            f"({MAX_TASK_FILE_BYTES} bytes), the most a goal or pose file may have"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise TaskFileError(
            f"{path}: not a UTF-8 text (JSON) file: byte {error.object[error.start]:#04x} at "
            f"offset {error.start}"
        ) from None
    too_deep_at = _json_too_deep_at(text, MAX_JSON_DEPTH)
    if too_deep_at is not None:
        line = text.count("\n", 0, too_deep_at) + 1
        column = too_deep_at - (text.rfind("\n", 0, too_deep_at) + 1) + 1
        raise TaskFileError(
            f"{path}: JSON nested deeper than {MAX_JSON_DEPTH} levels at line {line} column "
            f"{column}"
        )
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise TaskFileError(
            f"{path}: invalid JSON at line {error.lineno} column {error.colno}: {error.msg}"
        ) from None
    except ValueError as error:  # e.g. an integer of more than 4300 digits
        raise TaskFileError(f"{path}: invalid JSON: {str(error).split(';')[0]}") from None
    except RecursionError:  # a safety net: the depth scan refuses such files first
        raise TaskFileError(f"{path}: JSON nested too deep") from None


def _json_too_deep_at(text: str, max_depth: int) -> int | None:
    """Offset of the first bracket nesting deeper than ``max_depth``, or ``None``.

    Strings are skipped, so brackets inside them do not count; malformed text is left to
    ``json.loads`` to report.
    """
    depth = 0
    for match in _JSON_STRING_OR_BRACKET.finditer(text):
        token = match.group()
        if token in ("[", "{"):
            depth += 1
            if depth > max_depth:
                return match.start()
        elif token in ("]", "}"):
            depth -= 1
    return None


def _pose_from_dict(data: object, source: str, prefix: str) -> Pose:
    where = prefix.rstrip(".") or "top level"
    if not isinstance(data, dict):
        raise TaskFileError(f"{source}: field '{where}' must be a JSON object")
    position = _number_list(data, "position", 3, source, prefix)
    orientation = _number_list(data, "orientation", 4, source, prefix)
    norm = float(np.linalg.norm(orientation))
    if norm < 1e-6:
        raise TaskFileError(
            f"{source}: field '{prefix}orientation' is a zero quaternion; expected unit xyzw"
        )
    return Pose(position=position, orientation=orientation / norm)


def _number_list(
    data: dict[str, Any], key: str, size: int, source: str, prefix: str
) -> NDArray[np.float64]:
    name = f"{prefix}{key}"
    if key not in data:
        raise TaskFileError(f"{source}: missing field '{name}'")
    values = data[key]
    if not isinstance(values, list) or len(values) != size:
        raise TaskFileError(f"{source}: field '{name}' must be a list of {size} numbers")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise TaskFileError(
            f"{source}: field '{name}' must contain only numbers, got {_excerpts.repr(values)}"
        )
    array = np.array(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise TaskFileError(f"{source}: field '{name}' contains NaN or infinity: {values}")
    return array
