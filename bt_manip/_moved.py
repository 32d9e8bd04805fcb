"""Old import paths of bt_manip 0.1, kept for one release with a DeprecationWarning.

bt_manip 0.2 moved its modules into rooms (``bt_manip.framework``, ``bt_manip.control``, ...).
This table is the one place that knows the old flat names: importing ``bt_manip.manifest`` still
works, warns once, and gives the module at its new home (the same module object, so
``isinstance`` checks and monkeypatching agree). It will be removed in bt_manip 0.3.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings
from types import ModuleType
from typing import Any

MOVED_MODULES: dict[str, str] = {
    "bt_manip.manifest": "bt_manip.framework.manifest",
    "bt_manip.primitive": "bt_manip.framework.primitive",
    "bt_manip.registry": "bt_manip.framework.registry",
    "bt_manip.spec": "bt_manip.framework.spec",
    "bt_manip.spec_yaml": "bt_manip.framework.spec_yaml",
    "bt_manip.validation": "bt_manip.framework.validation",
    "bt_manip.build": "bt_manip.framework.build",
    "bt_manip.decorators": "bt_manip.framework.decorators",
    "bt_manip.clock": "bt_manip.framework.clock",
    "bt_manip.context": "bt_manip.framework.context",
    "bt_manip.blackboard": "bt_manip.framework.blackboard",
    "bt_manip.events": "bt_manip.framework.events",
    "bt_manip.runner": "bt_manip.framework.runner",
    "bt_manip.display": "bt_manip.framework.display",
    "bt_manip.errors": "bt_manip.framework.errors",
    "bt_manip.command": "bt_manip.control.command",
    "bt_manip.robot": "bt_manip.control.robot",
    "bt_manip.kinematics": "bt_manip.control.kinematics",
    "bt_manip.chain_kernels": "bt_manip.control.chain_kernels",
    "bt_manip.impedance": "bt_manip.control.impedance",
    "bt_manip.forces": "bt_manip.control.forces",
    "bt_manip.active_set": "bt_manip.control.active_set",
    "bt_manip.motion": "bt_manip.control.motion",
    "bt_manip.estimation": "bt_manip.control.estimation",
    "bt_manip.rotations": "bt_manip.control.rotations",
    "bt_manip.platform": "bt_manip.sim.platform",
    "bt_manip.camera": "bt_manip.sim.camera",
    "bt_manip.faults": "bt_manip.sim.faults",
    "bt_manip.cuboid": "bt_manip.task.cuboid",
    "bt_manip.grasp_geometry": "bt_manip.manipulation.grasp_geometry",
    "bt_manip.collision": "bt_manip.manipulation.collision",
    "bt_manip.grasp_control": "bt_manip.manipulation.held_object",
    "bt_manip.episode": "bt_manip.episodes.episode",
    "bt_manip.evaluation": "bt_manip.episodes.evaluation",
    "bt_manip.plotting": "bt_manip.episodes.plotting",
    "bt_manip.check": "bt_manip.episodes.check",
    "bt_manip.video": "bt_manip.episodes.video",
    "bt_manip.cli_eval": "bt_manip.cli.evaluation",
    "bt_manip.scenarios": "bt_manip.testing.pinch_hold",
}
"""Old module path -> new module path. ``bt_manip.task``, ``bt_manip.testing`` and
``bt_manip.cli`` are packages now; their old contents live in ``bt_manip.task.goals``,
``bt_manip.testing.fakes`` and ``bt_manip.cli.main``, which their packages forward to."""


def warn_moved(old: str, new: str, stacklevel: int = 3) -> None:
    """Warn that ``old`` (a module or attribute path) is deprecated in favour of ``new``."""
    warnings.warn(
        f"{old} moved to {new}; the old path is removed in bt_manip 0.3",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolve an old flat module name to the module at its new home."""

    def find_spec(self, fullname, path=None, target=None):  # noqa: ARG002 - finder protocol
        if fullname not in MOVED_MODULES:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec) -> ModuleType:
        new = MOVED_MODULES[spec.name]
        warn_moved(spec.name, new, stacklevel=6)
        return importlib.import_module(new)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the module at its new home is already executed."""


def install() -> None:
    """Put the finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(finder, _MovedModuleFinder) for finder in sys.meta_path):
        sys.meta_path.append(_MovedModuleFinder())


def old_name_forwarder(package: str, module: str) -> Any:
    """A module ``__getattr__`` for ``package``, a flat module of 0.1 that became a package.

    Submodules of the package import as usual; any other public name of ``module`` (where the
    old flat module's contents went) is returned with a DeprecationWarning. Use as
    ``__getattr__ = old_name_forwarder(__name__, "bt_manip.task.goals")``.
    """

    def forward(name: str) -> Any:
        if importlib.util.find_spec(f"{package}.{name}") is not None:
            return importlib.import_module(f"{package}.{name}")  # a submodule, not an old name
        target = importlib.import_module(module)
        if name.startswith("_") or not hasattr(target, name):
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        warn_moved(f"{package}.{name}", f"{module}.{name}")
        return getattr(target, name)

    return forward
