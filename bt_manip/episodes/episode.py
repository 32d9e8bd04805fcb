"""One task episode with the real collaborators: platform, kinematics, controller, estimator.

:func:`run_episode` is what ``bt-manip run`` calls::

    result = run_episode(level=1, seed=3, duration_s=120.0)
    write_outputs(result, Path("runs/level1-seed3"))

It samples (or takes) the goal and the initial object pose from ``seed``, builds the
:class:`~bt_manip.framework.context.Context` (``CuboidPlatform``, ``TriFingerKinematics``,
``ImpedanceController``, the pose estimator when available), builds the tree from the registry,
runs it with the :class:`~bt_manip.framework.runner.Runner` and closes the platform. The heavy
simulator
modules are imported here only, so the rest of the framework stays importable without them.

Fault injection (``faults``, see :mod:`bt_manip.sim.faults` and ``docs/reliability.md``) changes the
platform's camera noise, cuboid mass and fingertip friction, and adds a
:class:`~bt_manip.sim.faults.DropInjector` step hook; the drawn values are recorded in result.json
(``faults``). ``video_path`` adds a :class:`bt_manip.episodes.video.VideoRecorder` step hook;
``telemetry`` a :class:`bt_manip.episodes.telemetry.Telemetry` (tips, targets, forces, estimate
and score at 100 Hz, for ``telemetry.npz`` and the Rerun recording).
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from bt_manip.control.loop import checked_action_lead
from bt_manip.episodes.run_dir import RESULT_FILE, TRAJECTORY_FILE
from bt_manip.framework.blackboard import clear_namespace
from bt_manip.framework.build import build
from bt_manip.framework.clock import SimulationClock
from bt_manip.framework.context import Context
from bt_manip.framework.events import EventLog
from bt_manip.framework.registry import Registry, default_registry
from bt_manip.framework.runner import EpisodeResult, Runner, RunnerConfig, pose_dict
from bt_manip.framework.spec import TreeSpec
from bt_manip.framework.tree_catalogue import TreeCatalogue, load_tree
from bt_manip.sim.faults import DropInjector, FaultConfig


def default_out_dir(level: int, seed: int, root: str | os.PathLike[str] = "runs") -> Path:
    """``runs/level<N>-seed<S>-<YYYYmmdd-HHMMSS>``, with a suffix if that already exists."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"level{level}-seed{seed}-{stamp}"
    candidate, index = base, 1
    while candidate.exists():
        index += 1
        candidate = Path(f"{base}-{index}")
    return candidate


def read_goal(path: str | os.PathLike[str]) -> Any:
    """Read an RRC goal.json (:func:`bt_manip.task.goals.read_goal_file`), also for non-text files.

    Raises:
        TaskFileError: the file is unreadable, not UTF-8 text, or not a valid goal.
    """
    from bt_manip.task import goals as task

    return _read_task_file(task.read_goal_file, path)


def read_initial_pose(path: str | os.PathLike[str]) -> Any:
    """Read an initial pose file (:func:`bt_manip.task.goals.read_pose_file`), also for non-text
    files.

    Raises:
        TaskFileError: the file is unreadable, not UTF-8 text, or not a valid initial pose.
    """
    from bt_manip.task import goals as task

    return _read_task_file(task.read_pose_file, path)


def _read_task_file(reader: Callable[[Any], Any], path: str | os.PathLike[str]) -> Any:
    from bt_manip.task.goals import TaskFileError

    try:
        return reader(path)
    except UnicodeDecodeError as exc:  # task.py reads text; garbage bytes end up here
        raise TaskFileError(
            f"{path}: not a UTF-8 text (JSON) file: byte {exc.object[exc.start]:#04x} at "
            f"offset {exc.start}"
        ) from None


def make_context(platform: Any, seed: int) -> Context:
    """The real context around ``platform``: kinematics, impedance controller, contact-force QP,
    estimator.

    The controller gets a :class:`TriFingerKinematics` of its own (the control loop's per-step
    state); ``context.kinematics`` is the tree's, for planning and tip positions, so the two
    never share scratch state when the loop runs on its own thread (real-time mode).

    The shared grasp planner is built here, before the first action, not at the first grasp:
    its collision model loads a URDF in one GIL-holding pybullet call (about 0.1 s), which in
    real-time mode would stall the control loop.
    """
    from bt_manip.control.estimation import ObjectPoseEstimator
    from bt_manip.control.forces import ContactForceAllocator
    from bt_manip.control.impedance import ImpedanceController
    from bt_manip.control.kinematics import TriFingerKinematics
    from bt_manip.manipulation import grasp_planner

    kinematics = TriFingerKinematics()
    controller = ImpedanceController(TriFingerKinematics())
    estimator = ObjectPoseEstimator()
    context = Context(
        clock=SimulationClock(platform.time_step_s),
        platform=platform,
        kinematics=kinematics,
        controller=controller,
        force_allocator=ContactForceAllocator(),
        estimator=estimator,
        rng=np.random.default_rng([seed, 1]),
        time_step_s=platform.time_step_s,
    )
    grasp_planner(context)
    return context


def run_episode(
    *,
    level: int | None = None,
    goal_file: str | os.PathLike[str] | None = None,
    init_file: str | os.PathLike[str] | None = None,
    seed: int = 0,
    duration_s: float = 120.0,
    tree: str | os.PathLike[str] | TreeSpec | None = None,
    registry: Registry | None = None,
    trees: TreeCatalogue | None = None,
    visualization: bool = False,
    tick_rate_hz: float = 250.0,
    events_path: str | os.PathLike[str] | None = None,
    echo: IO[str] | None = None,
    live: IO[str] | None = None,
    faults: FaultConfig | None = None,
    video_path: str | os.PathLike[str] | None = None,
    video_fps: float = 12.0,
    step_hooks: Sequence[Callable[[int, float], None]] = (),
    realtime: bool = False,
    realtime_config: Any = None,
    realtime_inline: bool = False,
    realtime_backend: str = "process",
    realtime_planning: str | None = None,
    realtime_action_lead_steps: int | None = None,
    platform: str = "sim",
    telemetry: Any = None,
) -> EpisodeResult:
    """Run one episode of the task and return its result (``metadata`` filled for result.json).

    Args:
        level: task level 1..4; taken from ``goal_file`` when given (they must agree).
        goal_file: RRC goal.json; default a goal sampled from ``seed``.
        init_file: initial object pose file; default a pose sampled from ``seed``.
        seed: seeds the goal / initial pose sampling, the camera noise and ``context.rng``.
        duration_s: episode length [s] of simulation time.
        tree: a :class:`~bt_manip.framework.spec.TreeSpec` (e.g. from the Python builder of
            :mod:`bt_manip.framework.spec`), a tree file, or a tree name (stock or a plugin's,
            see :mod:`bt_manip.framework.tree_catalogue`); default ``level<N>``.
        registry: primitive registry; default the installed plugins.
        trees: where tree names are looked up; default the installed named trees.
        visualization: open the pybullet GUI.
        tick_rate_hz: tree tick rate [Hz].
        events_path: where to write the JSONL event log (``None``: not written).
        echo: stream to print events to as they happen.
        live: stream for a live unicode tree view.
        faults: camera noise, drop, friction and mass randomisation (values drawn from
            ``seed``, see :mod:`bt_manip.sim.faults`); ``None`` runs the nominal platform.
        video_path: write a video of the episode there
        (:class:`bt_manip.episodes.video.VideoRecorder`).
        video_fps: frames per second of the video [Hz of simulation time].
        step_hooks: extra ``hook(step, t)`` callables run before every physics step.
        realtime: run in real-time mode (``docs/realtime.md``): the simulator steps at 1 kHz on
            the wall clock in a backend of its own (``realtime_backend``), the control loop
            runs on a thread of its own beside the tree
            (:class:`bt_manip.framework.realtime_runner.RealTimeRunner`); ``result.realtime``
            reports repetitions and timing. Not deterministic; stepped mode stays the default.
        realtime_config: a :class:`bt_manip.sim.realtime.RealTimeConfig` (repetition limit...).
        platform: ``"sim"`` (the simulator) or ``"robot"``: the TriFingerPro through
            robot_fingers (:mod:`bt_manip.hardware.robot_fingers`), always real-time, goal from
            ``goal_file``; no true pose, so the score is 0 and ``result.realtime`` has no
            repetition counts (the robot's backend keeps those).
        realtime_inline: with ``realtime``: the baseline, tick and control step interleaved
            in one thread as in stepped mode (benchmarks only).
        realtime_backend: with ``realtime`` in simulation: ``"process"`` (the default: the
            simulator in a child process, :class:`bt_manip.sim.realtime_process.
            ProcessRealTimePlatform`, as robot_interfaces' multi-process backend) or
            ``"thread"`` (a backend thread in this process,
            :class:`bt_manip.sim.realtime.RealTimePlatform`; it shares the GIL with the loop).
        realtime_planning: with ``realtime``: where the grasp searches of the tree's planning
            jobs run (:mod:`bt_manip.manipulation.planning`): ``"process"`` (a planning process
            beside the tree, the default in real time) or ``"inline"`` (in the tick, as in
            stepped mode; the default of ``realtime_inline``, the benchmark baseline).
        realtime_action_lead_steps: with ``realtime`` (threaded, not ``realtime_inline``): the
            action computed from observation t is applied at step t + this (1 to
            ``MAX_ACTION_LEAD_STEPS``); ``None``: the control loop's default
            (``bt_manip.control.loop.ACTION_LEAD_STEPS``, docs/realtime.md).
        telemetry: a :class:`bt_manip.episodes.telemetry.Telemetry` to fill (attached to the
            controller and the cost, run as a step hook); ``None``: none. The episode's results
            are the same bit for bit with or without it.

    Raises:
        ValueError: contradictory or invalid arguments (e.g. ``level`` vs the goal file).
        TaskFileError, TreeFileError, ValidationError: bad input files.
    """
    from bt_manip.sim.platform import CuboidPlatform
    from bt_manip.task import goals as task

    if faults is None:
        faults = FaultConfig()
    if not isinstance(faults, FaultConfig):
        raise TypeError(f"faults must be a bt_manip.sim.faults.FaultConfig, got {faults!r}")
    latest_drop = faults.latest_drop_s
    if latest_drop is not None and latest_drop >= duration_s:
        raise ValueError(
            f"faults.drop_at_s (--drop-at) must be before the end of the episode "
            f"({duration_s:g} s), got {latest_drop:g} s"
        )
    if platform not in ("sim", "robot"):
        raise ValueError(f"platform must be 'sim' or 'robot', got {platform!r}")
    if realtime_backend not in ("process", "thread"):
        raise ValueError(
            f"realtime_backend must be 'process' or 'thread', got {realtime_backend!r}"
        )
    if realtime_planning is None:
        realtime_planning = "inline" if realtime_inline else "process"
    if realtime_planning not in ("process", "inline"):
        raise ValueError(
            f"realtime_planning must be 'process' or 'inline', got {realtime_planning!r}"
        )
    if realtime_action_lead_steps is not None:
        checked_action_lead(realtime_action_lead_steps, "realtime_action_lead_steps")
        if realtime_inline:
            raise ValueError(
                "realtime_action_lead_steps sets the threaded control loop; the inline baseline "
                "(realtime_inline) always computes one step ahead"
            )
    if platform == "robot":
        if goal_file is None:
            raise ValueError("platform='robot' reads the goal from a goal file (goal_file)")
        realtime = True
    unsupported = _realtime_unsupported(faults, video_path, step_hooks, telemetry)
    if realtime and unsupported:
        raise ValueError(f"real-time mode does not support {unsupported} yet")
    injected = faults.realise(seed)
    rng = np.random.default_rng(seed)
    if goal_file is not None:
        goal = read_goal(goal_file)
        if level is not None and level != goal.level:
            raise ValueError(
                f"--level {level} contradicts {goal_file}, whose difficulty is {goal.level}"
            )
        level = goal.level
    else:
        if level is None:
            raise ValueError("level is required when no goal file is given")
        goal = task.sample_goal(level, rng)
    initial_pose = (
        read_initial_pose(init_file) if init_file is not None else task.sample_initial_pose(rng)
    )
    tree = tree if tree is not None else f"level{level}"
    spec = load_tree(tree, trees)
    registry = registry or default_registry()
    platform_name, platform = platform, None
    if platform_name == "robot":
        from bt_manip.hardware.robot_fingers import RobotFingersPlatform

        platform = RobotFingersPlatform()
    else:
        make_simulator = functools.partial(
            CuboidPlatform,
            initial_object_pose=initial_pose,
            config=injected.platform_config(),
            seed=seed,
            visualization=visualization,
        )
        if not realtime:
            platform = make_simulator()
        elif realtime_backend == "process":
            from bt_manip.sim.realtime_process import ProcessRealTimePlatform

            platform = ProcessRealTimePlatform(make_simulator, realtime_config)
        else:
            from bt_manip.sim.realtime import RealTimePlatform

            platform = RealTimePlatform(make_simulator(), realtime_config)
    dropper = DropInjector(platform, injected)
    hooks: list[Callable[[int, float], None]] = []
    if injected.drop_at_s is not None:
        hooks.append(dropper)
    events: EventLog | None = None
    recorder = None
    built = None
    planning = None
    try:
        if video_path is not None:
            recorder = _video_recorder(platform, video_path, video_fps, goal.pose)

            def capture_video(step: int, t: float) -> None:
                recorder.maybe_capture(step)

            hooks.append(capture_video)
        hooks.extend(step_hooks)
        events = EventLog(events_path, echo=echo)
        context = make_context(platform, seed)
        built = build(spec, registry, context)
        if realtime and realtime_planning == "process":
            from bt_manip.manipulation import PLANNING_KEY, ProcessPlanning

            # The primitives' modules hold their jobs: imported before the first action.
            modules = sorted({type(leaf).__module__ for leaf in built.leaves()})
            # SCHED_IDLE: the loop and the backend preempt a search at once (docs/realtime.md).
            planning = context.extras[PLANNING_KEY] = ProcessPlanning(
                preload=modules, idle_policy=True
            )

        def cost_fn(pose: Any) -> float:
            return task.evaluate(goal, pose)

        if telemetry is not None:
            telemetry.attach(context)
            cost_fn = telemetry.wrap_cost(cost_fn)
            hooks.append(telemetry)
        runner_class: Any = Runner
        extra: dict[str, Any] = {}
        if realtime:
            from bt_manip.framework.realtime_runner import RealTimeRunner

            runner_class, extra = RealTimeRunner, {"inline": realtime_inline}
            if realtime_action_lead_steps is not None:
                extra["action_lead_steps"] = realtime_action_lead_steps
        runner = runner_class(
            built,
            goal_pose=goal.pose,
            level=level,
            cost_fn=cost_fn,
            config=RunnerConfig(tick_rate_hz=tick_rate_hz, duration_s=duration_s),
            events=events,
            live=live,
            step_hooks=hooks,
            **extra,
        )
        result = runner.run()
        if realtime and result.realtime is not None:
            from bt_manip.manipulation import planning_service

            result.realtime.update(planning_service(context).report())
    finally:
        if recorder is not None:
            recorder.close()
        if events is not None:
            events.close()
        if planning is not None:
            planning.close()
        platform.close()
        if built is not None:
            clear_namespace(built.namespace)
    result.metadata = {
        "difficulty": level,
        "seed": seed,
        "tree": tree_label(tree, spec),
        "duration_s": duration_s,
        "goal": pose_dict(goal.pose),
        "initial_pose": pose_dict(initial_pose),
        "faults": {
            **injected.to_dict(),
            "drop": dropper.report(),
            "camera": getattr(platform, "camera_fault_report", lambda: None)(),
        },
    }
    if video_path is not None:
        result.metadata["video"] = str(video_path)
    return result


def tree_label(tree: str | os.PathLike[str] | TreeSpec, spec: TreeSpec) -> str:
    """What result.json records as ``tree``: the file a tree was read from, else the name it
    was given by, else ``<TreeSpec MAIN>`` for a spec built in Python."""
    if spec.source is not None and Path(spec.source).is_file():
        return spec.source
    if not isinstance(tree, TreeSpec):
        return os.fspath(tree)
    return f"<TreeSpec {spec.main}>"


def run(
    tree: str | os.PathLike[str] | TreeSpec | None = None,
    *,
    level: int | None = None,
    seed: int = 0,
    duration_s: float = 120.0,
    out: str | os.PathLike[str] | None = None,
    **options: Any,
) -> EpisodeResult:
    """Run one episode of ``tree`` and, with ``out``, write its outputs there: the one-call form
    of :func:`run_episode` + :func:`write_outputs` (also ``bt_manip.run``)::

        from bt_manip.framework.spec import P, sequence, tree
        spec = tree("mine", sequence(P.Grasp(), P.Reposition(target="{goal_pose}"), memory=True))
        result = run(spec, level=1, duration_s=10, out="runs/mine")
        print(result.score, result.tree_status)

    Args:
        tree: a TreeSpec, a tree file or a tree name; default ``level<N>``.
        level: task level 1..4; default 1 (or the ``goal_file``'s difficulty when one is given).
        seed: seeds goal, initial pose, noise and faults.
        duration_s: episode length [s] of simulation time.
        out: directory for result.json, trajectory.npz and events.jsonl; ``None`` writes nothing.
        **options: any other keyword of :func:`run_episode` (``faults``, ``goal_file``, ...).

    Raises:
        ValueError, TypeError: as :func:`run_episode`; ``events_path`` together with ``out``.
    """
    if level is None and options.get("goal_file") is None:
        level = 1
    if out is not None:
        if options.get("events_path") is not None:
            raise ValueError("give either out (events.jsonl goes there) or events_path, not both")
        Path(out).mkdir(parents=True, exist_ok=True)
        options["events_path"] = Path(out) / "events.jsonl"
    result = run_episode(tree=tree, level=level, seed=seed, duration_s=duration_s, **options)
    if out is not None:
        write_outputs(result, out, telemetry=options.get("telemetry"))
    return result


def _realtime_unsupported(
    faults: FaultConfig, video_path: Any, step_hooks: Sequence[Any], telemetry: Any
) -> str:
    """What of the request real-time mode cannot do (step hooks act between physics steps,
    which belong to the backend there); empty when nothing."""
    unsupported = []
    if faults.latest_drop_s is not None:
        unsupported.append("drop injection")
    if video_path is not None:
        unsupported.append("video recording")
    if step_hooks:
        unsupported.append("step hooks")
    if telemetry is not None:
        unsupported.append("Rerun recording (--rerun)")
    return ", ".join(unsupported)


def _video_recorder(platform: Any, path: str | os.PathLike[str], fps: float, goal_pose: Any) -> Any:
    """A :class:`bt_manip.episodes.video.VideoRecorder` on ``platform`` writing ``path`` (goal
    drawn)."""
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps <= 1000:
        raise ValueError(f"video_fps must be in (0, 1000] Hz, got {fps!r}")
    try:
        from bt_manip.episodes.video import VideoRecorder
    except ImportError as exc:
        raise ValueError(
            f"--video needs bt_manip.episodes.video, which cannot be imported: {exc}"
        ) from None
    return VideoRecorder(platform, path, fps, goal_pose=goal_pose)


def write_outputs(
    result: EpisodeResult, out_dir: str | os.PathLike[str], telemetry: Any = None
) -> tuple[Path, Path]:
    """Write ``out_dir/result.json`` and ``out_dir/trajectory.npz``; return their paths.

    ``trajectory.npz`` holds, one row per 1 kHz step: ``object_position`` (N, 3) [m] and
    ``object_orientation`` (N, 4) xyzw (true pose after the step), ``torque`` (N, 9) [N m] (sent
    in the step, after clipping), ``joint_position`` (N, 9) [rad] and ``joint_velocity`` (N, 9)
    [rad/s] (robot observation after the step). ``bt-manip check`` reads it. With ``telemetry``
    (a filled :class:`bt_manip.episodes.telemetry.Telemetry`) also ``out_dir/telemetry.npz``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result_path = out / RESULT_FILE
    result_path.write_text(json.dumps(result.to_dict(), indent=2) + "\n", encoding="utf-8")
    trajectory_path = out / TRAJECTORY_FILE
    np.savez_compressed(
        trajectory_path,
        object_position=result.object_position,
        object_orientation=result.object_orientation,
        torque=result.torque,
        joint_position=result.joint_position,
        joint_velocity=result.joint_velocity,
    )
    if telemetry is not None:
        from bt_manip.episodes.run_dir import TELEMETRY_FILE

        telemetry.write(out / TELEMETRY_FILE)
    return result_path, trajectory_path
