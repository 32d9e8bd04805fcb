"""A fake ``TriFingerPlatformWithObjectFrontend`` with the documented blocking semantics.

Time does not run on its own here: the test calls :meth:`FakeFrontend.tick` to let one robot
step happen. ``append_desired_action`` returns at once with the index the action will be
applied at; ``get_robot_observation(t)`` blocks until step ``t`` happened (raises after
``block_timeout_s`` so a broken test fails instead of hanging); a step that finds no action for
its index repeats the previous one and counts it, as robot_interfaces' real-time backend does.
Camera frames carry wall-clock-like stamps (``epoch_s`` + platform time - ``delay_s``).
"""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import numpy as np


class FakeFrontend:
    """Robot-shaped fake: joints stay where they are; the object pose is settable.

    Args:
        epoch_s: wall-clock time of index 0 [s] (the robot stamps in Unix time).
        delay_s: camera frames show the pose captured this long before the step [s].
        block_timeout_s: how long an observation read may block before raising [s].
    """

    def __init__(self, epoch_s: float = 1.6e9, delay_s: float = 0.09, block_timeout_s: float = 30):
        self.epoch_s, self.delay_s, self.block_timeout_s = epoch_s, delay_s, block_timeout_s
        self._condition = threading.Condition()
        self.actions: list[Any] = []  # desired action per index (repeated ones included)
        self.repetitions = 0
        self.steps = 0  # observations 0 .. steps - 1 exist
        self.q = np.array([0.0, 0.9, -1.7] * 3)
        self.object_position = np.array([0.0, 0.0, 0.01])

    @staticmethod
    def Action(torque: Any = None, position: Any = None) -> SimpleNamespace:  # noqa: N802
        return SimpleNamespace(torque=np.asarray(torque, dtype=float), position=position)

    def append_desired_action(self, action: Any) -> int:
        with self._condition:
            self.actions.append(action)
            self._condition.notify_all()
            return len(self.actions) - 1

    def tick(self) -> None:
        """One robot step: publish observation ``steps``, repeat the action if it is missing."""
        with self._condition:
            t = self.steps
            self.steps += 1
            if len(self.actions) <= t and self.actions:
                self.actions.append(self.actions[-1])
                self.repetitions += 1
            self._condition.notify_all()

    def _wait(self, t: int) -> None:
        with self._condition:
            if not self._condition.wait_for(lambda: self.steps > t, self.block_timeout_s):
                raise TimeoutError(f"FakeFrontend: step {t} never happened")

    def get_robot_observation(self, t: int) -> SimpleNamespace:
        self._wait(t)
        return SimpleNamespace(position=self.q.copy(), velocity=np.zeros(9), torque=np.zeros(9))

    def get_camera_observation(self, t: int) -> SimpleNamespace:
        self._wait(t)
        pose = SimpleNamespace(
            position=self.object_position.copy(),
            orientation=np.array([0.0, 0.0, 0.0, 1.0]),
            confidence=1.0,
        )
        stamp = self.epoch_s + t * 0.001 - self.delay_s
        camera = SimpleNamespace(image=None, timestamp=stamp)
        return SimpleNamespace(
            object_pose=pose, filtered_object_pose=pose, cameras=(camera, camera, camera)
        )

    def get_timestamp_ms(self, t: int) -> float:
        return (self.epoch_s + t * 0.001) * 1000.0

    def get_current_timeindex(self) -> int:
        return self.steps - 1
