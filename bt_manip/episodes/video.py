"""Headless episode video: pybullet's TinyRenderer frames, saved as an animated GIF (Pillow).

A :class:`VideoRecorder` is called once per physics step and renders a frame every
``1 / fps`` seconds of simulation time::

    recorder = VideoRecorder(platform, "episode.gif", fps=12, goal_pose=goal.pose)
    for step in range(n_steps):
        ...                                   # one control step, platform.append_desired_action
        recorder.maybe_capture(step)
    recorder.close()                          # writes the GIF

Rendering uses ``pybullet.getCameraImage`` with ``ER_TINY_RENDERER`` on the platform's own client
(``platform.pybullet_client_id``), so it works without a display and never changes the physics.
For visibility the recorder paints the cuboid red (a visual-only change) and draws the goal pose
as a green wireframe onto each image (projected in 2D, not a body in the simulation). The
elapsed simulation time is written in a corner.

Cost: rendering dominates (wall time per frame and memory per frame: docs/evaluation.md). Frames
are kept in memory palettised until :meth:`VideoRecorder.close`, so memory grows with
``fps * duration``. ``speedup`` plays the GIF faster than real time (e.g. 4: a 2 minute episode
in 30 s).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet
from numpy.typing import NDArray

from bt_manip.control.robot import TIME_STEP_S
from bt_manip.validators import integer, positive_number

CUBOID_COLOUR_RGBA = (0.85, 0.15, 0.1, 1.0)
GOAL_COLOUR_RGB = (40, 220, 70)
_CUBOID_HALF_EXTENTS_M = np.array([0.01, 0.04, 0.01])
_EDGES = (
    (0, 1), (2, 3), (4, 5), (6, 7),  # along x
    (0, 2), (1, 3), (4, 6), (5, 7),  # along y
    (0, 4), (1, 5), (2, 6), (3, 7),  # along z
)  # fmt: skip


@dataclass(frozen=True)
class CameraView:
    """Where the virtual camera looks from (pybullet's yaw / pitch / distance convention).

    Attributes:
        target_m: point looked at, world frame [m].
        distance_m: camera distance from the target [m].
        yaw_deg / pitch_deg: camera yaw about world z and pitch (negative: looking down) [deg].
        fov_deg: vertical field of view [deg].
    """

    target_m: tuple[float, float, float] = (0.0, 0.0, 0.03)
    distance_m: float = 0.5
    yaw_deg: float = 0.0
    pitch_deg: float = -50.0
    fov_deg: float = 45.0


class VideoRecorder:
    """Captures TinyRenderer frames of a platform at a reduced rate and writes an animated GIF.

    Args:
        platform: a :class:`~bt_manip.sim.platform.CuboidPlatform` (needs ``pybullet_client_id``,
            ``object_id`` and ``time_step_s``).
        path: GIF file to write on :meth:`close` (parent directories are created).
        fps: frames per second of *simulation* time (default 12).
        width / height: image size [px] (default 320 x 240).
        speedup: playback speed relative to simulation time (default 1: real time).
        goal_pose: optional goal (``position`` (3,) [m], ``orientation`` (4,) xyzw, world frame)
            drawn as a green wireframe.
        view: camera placement; default :class:`CameraView`.
        colour_cuboid: paint the cuboid red for contrast (visual only).
    """

    def __init__(
        self,
        platform: Any,
        path: str | os.PathLike[str],
        fps: float = 12.0,
        width: int = 320,
        height: int = 240,
        speedup: float = 1.0,
        goal_pose: Any = None,
        view: CameraView | None = None,
        colour_cuboid: bool = True,
    ) -> None:
        self.fps = positive_number(fps, "fps")
        self.speedup = positive_number(speedup, "speedup")
        for name, value in (("width", width), ("height", height)):
            integer(value, name, low=16, high=4096)
        if not hasattr(platform, "pybullet_client_id"):
            raise TypeError(
                f"platform must have a pybullet_client_id, got {type(platform).__name__}"
            )
        self.platform = platform
        self.path = Path(path)
        self.width, self.height = width, height
        self.view = view or CameraView()
        self.client = int(platform.pybullet_client_id)
        self.time_step_s = float(getattr(platform, "time_step_s", TIME_STEP_S))
        self.frames: list[Any] = []
        self._next_frame_s = 0.0
        self._closed = False
        self._view_matrix = pybullet.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=list(self.view.target_m),
            distance=self.view.distance_m,
            yaw=self.view.yaw_deg,
            pitch=self.view.pitch_deg,
            roll=0.0,
            upAxisIndex=2,
            physicsClientId=self.client,
        )
        self._projection_matrix = pybullet.computeProjectionMatrixFOV(
            fov=self.view.fov_deg,
            aspect=width / height,
            nearVal=0.01,
            farVal=3.0,
            physicsClientId=self.client,
        )
        self._goal_pixels = None if goal_pose is None else self._project_goal(goal_pose)
        if colour_cuboid and hasattr(platform, "object_id"):
            pybullet.changeVisualShape(
                platform.object_id,
                -1,
                rgbaColor=list(CUBOID_COLOUR_RGBA),
                physicsClientId=self.client,
            )

    # ------------------------------------------------------------------ capture
    def maybe_capture(self, step: int) -> bool:
        """Render a frame if simulation time ``step * time_step_s`` reached the next frame time.

        Returns:
            True when a frame was captured.
        """
        if self._closed:
            raise RuntimeError(f"VideoRecorder for {self.path} is closed")
        t = step * self.time_step_s
        if t + 1e-9 < self._next_frame_s:
            return False
        self.capture(t)
        self._next_frame_s += 1.0 / self.fps
        while self._next_frame_s <= t:  # steps were skipped: do not burst frames
            self._next_frame_s += 1.0 / self.fps
        return True

    def capture(self, t: float | None = None) -> None:
        """Render one frame now, labelled with simulation time ``t`` [s] when given."""
        from PIL import Image, ImageDraw

        _, _, rgba, _, _ = pybullet.getCameraImage(
            self.width,
            self.height,
            self._view_matrix,
            self._projection_matrix,
            renderer=pybullet.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        pixels = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[:, :, :3]
        image = Image.fromarray(np.ascontiguousarray(pixels), "RGB")
        draw = ImageDraw.Draw(image)
        if self._goal_pixels is not None:
            for a, b in _EDGES:
                draw.line(
                    [tuple(self._goal_pixels[a]), tuple(self._goal_pixels[b])],
                    fill=GOAL_COLOUR_RGB,
                    width=1,
                )
        if t is not None:
            draw.rectangle((2, 2, 66, 14), fill=(0, 0, 0))
            draw.text((5, 3), f"t = {t:6.2f} s", fill=(255, 255, 255))
        self.frames.append(image.quantize(colors=128, method=Image.Quantize.MEDIANCUT))

    # ------------------------------------------------------------------ output
    def close(self) -> Path | None:
        """Write the GIF (if any frame was captured) and return its path; idempotent."""
        if self._closed:
            return self.path if self.frames else None
        self._closed = True
        if not self.frames:
            return None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        frame_ms = max(20, round(1000.0 / (self.fps * self.speedup) / 10) * 10)
        self.frames[0].save(
            self.path,
            save_all=True,
            append_images=self.frames[1:],
            duration=frame_ms,
            loop=0,
            optimize=False,
        )
        return self.path

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------ helpers
    def _project_goal(self, goal_pose: Any) -> NDArray[np.int64]:
        """Pixel coordinates (8, 2) of the goal cuboid's corners."""
        from scipy.spatial.transform import Rotation

        position = np.asarray(goal_pose.position, dtype=float).reshape(3)
        rotation = Rotation.from_quat(np.asarray(goal_pose.orientation, dtype=float).reshape(4))
        signs = np.array([[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
        corners = position + rotation.apply(signs * _CUBOID_HALF_EXTENTS_M)
        view = np.asarray(self._view_matrix, dtype=float).reshape(4, 4).T  # column-major
        projection = np.asarray(self._projection_matrix, dtype=float).reshape(4, 4).T
        clip = (projection @ view @ np.c_[corners, np.ones(8)].T).T
        ndc = clip[:, :2] / clip[:, 3:4]
        pixels = np.c_[(ndc[:, 0] + 1) / 2 * self.width, (1 - ndc[:, 1]) / 2 * self.height]
        return np.round(pixels).astype(np.int64)
