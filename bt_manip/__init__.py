"""bt_manip: behaviour trees for dexterous manipulation on the TriFingerPro.

The names a plugin author needs are importable from here::

    from bt_manip import Condition, Manifest, Param, Primitive, Status
    from bt_manip import FingertipTrajectory, MotionLimits, ObjectPath, run
    from bt_manip.manipulation import GraspState, plan_carry, ...   # the manipulation API

The package is import-light: each name loads its module (and that module's heavy dependencies:
pybullet, pinocchio, proxsuite) only when it is first used. The rooms, each with one role:

=================  ============================================================================
``framework``      tree machinery: manifests, primitive base classes, registry, specs + YAML,
                   validation, build, runner, context, clock, events, display (no robot)
``control``        the 1 kHz stack: robot constants, kinematics, impedance, contact forces,
                   trajectories, pose estimation, the fingertip command contract (no tree)
``sim``            the simulated TriFingerPro: platform, camera model, fault injection
``task``           the RRC 2020 Phase 3 task: the cuboid, levels, goals, the official cost
``manipulation``   the object library primitives share (public, see its docstring)
``episodes``       one episode and many: run, evaluate, check limits, plots, videos
``cli``            the ``bt-manip`` console script
``testing``        installed test support: fakes, fake primitives, the control-stack harness
=================  ============================================================================
"""

from __future__ import annotations

import importlib
from typing import Any

from bt_manip import _moved

__version__ = "0.2.0"

_PUBLIC: dict[str, str] = {
    # Writing primitives and conditions.
    "Primitive": "bt_manip.framework.primitive",
    "Condition": "bt_manip.framework.primitive",
    "Failure": "bt_manip.framework.primitive",
    "Manifest": "bt_manip.framework.manifest",
    "Param": "bt_manip.framework.manifest",
    "REQUIRED": "bt_manip.framework.manifest",
    "Context": "bt_manip.framework.context",
    "Status": "py_trees.common",
    # Commanding the fingertips.
    "FingertipCommand": "bt_manip.control.command",
    "ObjectCommand": "bt_manip.control.command",
    "PreparedCommand": "bt_manip.control.command",
    "FingertipSetpoint": "bt_manip.control.command",
    "HoldPosition": "bt_manip.control.command",
    "FingertipTrajectory": "bt_manip.control.motion",
    "ObjectTrajectory": "bt_manip.control.motion",
    "ObjectPath": "bt_manip.control.motion",
    "ObjectState": "bt_manip.control.motion",
    "MotionLimits": "bt_manip.control.motion",
    # Trees: building, validating, running.
    "TreeSpec": "bt_manip.framework.spec",
    "NodeSpec": "bt_manip.framework.spec",
    "Registry": "bt_manip.framework.registry",
    "default_registry": "bt_manip.framework.registry",
    "build": "bt_manip.framework.build",
    "run_episode": "bt_manip.episodes.episode",
    "run": "bt_manip.episodes.episode",
}
"""Public name -> the module that defines it."""

__all__ = sorted(_PUBLIC) + ["__version__"]


def __getattr__(name: str) -> Any:
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'bt_manip' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


_moved.install()
