"""The run context: heavy collaborators injected into every node, and the command channel.

The blackboard carries task data only (goal, level, object pose estimate, grasp, failures). Every
collaborator that is expensive, stateful or not serialisable lives here instead: the platform,
kinematics, impedance controller, force allocator, estimator, clock and random generator. The
runner builds one :class:`Context` per episode and hands it to every node of the tree at build
time.

The context is also the command channel from the tree to the 1 kHz control loop. A primitive
writes a :class:`~bt_manip.control.command.FingertipCommand` with :meth:`Context.set_command`,
which posts it, with its owner, as one whole value into ``context.mailbox``
(:class:`~bt_manip.control.mailbox.CommandMailbox`); the control loop
(:class:`~bt_manip.control.loop.ControlLoop`) takes the newest value at the start of each step
and samples its ``setpoint(t)``, in stepped and in real-time mode alike. Each command has an
*owner* (the node that wrote it): when a node stops (halted, failed, raised) it releases the
command only if it still owns it, so a node halted after its successor already started never
overwrites the successor's fresh command.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bt_manip.control.command import FingertipCommand, HoldPosition
from bt_manip.control.mailbox import CommandMailbox
from bt_manip.framework.clock import Clock, SimulationClock
from bt_manip.framework.errors import NodeExecutionError


@dataclass
class Context:
    """Collaborators and mutable run state shared by the nodes of one tree.

    Attributes:
        clock: simulation clock; nodes read time only from here [s].
        platform: the robot platform (``CuboidPlatform`` or a fake); nodes should rarely need it.
        kinematics: ``TriFingerKinematics``-like (``tip_positions(q)`` -> (3, 3) world [m]).
        controller: impedance controller (``torques(q, dq, setpoint)`` -> (9,) [N m]).
        force_allocator: contact-force QP (``ContactForceAllocator``), or ``None``.
        estimator: object pose estimator, or ``None``.
        rng: the episode's random generator (seeded): nodes draw randomness only from here.
        time_step_s: physics step [s].
        extras: further collaborators by name, for plugins (e.g. a planner).
        mailbox: the single-slot hand-over to the control loop; ``command`` and
            ``command_owner`` read its newest value.
        robot_observation: latest robot observation (``.position``, ``.velocity``, ``.torque``).
        errors: exceptions raised by node hooks during the current tick, for the runner.
    """

    clock: Clock = field(default_factory=SimulationClock)
    platform: Any = None
    kinematics: Any = None
    controller: Any = None
    force_allocator: Any = None
    estimator: Any = None
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    time_step_s: float = 0.001
    extras: dict[str, Any] = field(default_factory=dict)
    mailbox: CommandMailbox = field(default_factory=CommandMailbox)
    robot_observation: Any = None
    errors: list[NodeExecutionError] = field(default_factory=list)

    def now(self) -> float:
        """Current simulation time [s]."""
        return self.clock.now()

    @property
    def command(self) -> FingertipCommand | None:
        """The newest posted fingertip command; ``None`` before any (the loop then holds)."""
        posted = self.mailbox.latest
        return None if posted is None else posted.command

    @command.setter
    def command(self, command: FingertipCommand | None) -> None:
        self.mailbox.post(command, self.command_owner)

    @property
    def command_owner(self) -> object | None:
        """The node that posted ``command`` (``None`` for the runner)."""
        posted = self.mailbox.latest
        return None if posted is None else posted.owner

    @command_owner.setter
    def command_owner(self, owner: object | None) -> None:
        self.mailbox.post(self.command, owner)

    def set_command(self, command: FingertipCommand, owner: object | None = None) -> None:
        """Post ``command`` with its owner, one whole value, for the control loop's next step."""
        if not isinstance(command, FingertipCommand):
            raise TypeError(f"command must have a setpoint(t) method, got {type(command).__name__}")
        self.mailbox.post(command, owner)

    def tip_positions(self) -> NDArray[np.float64]:
        """Current fingertip positions (3, 3), world frame [m], from the latest observation."""
        if self.kinematics is None or self.robot_observation is None:
            raise RuntimeError("tip positions need context.kinematics and a robot observation")
        return np.asarray(
            self.kinematics.tip_positions(np.asarray(self.robot_observation.position)),
            dtype=float,
        ).reshape(3, 3)

    def hold_current_tips(self, owner: object | None = None) -> HoldPosition:
        """Command :class:`HoldPosition` at the current tips (zero force); return it."""
        command = HoldPosition(self.tip_positions())
        self.set_command(command, owner)
        return command

    def release(self, owner: object) -> bool:
        """If ``owner`` still owns the command, replace it by a hold at the current tips.

        Returns:
            True when the command was replaced (the owner's forces are gone), False when another
            node already owns the command.
        """
        if self.command_owner is not owner:
            return False
        self.hold_current_tips(owner=None)
        return True

    def report_error(self, error: NodeExecutionError) -> None:
        """Hand a node's exception to the runner (it halts the tree after the tick)."""
        self.errors.append(error)
