"""The rooms of bt_manip/ and the one direction of dependence between them (docs/architecture.md).

Read from the sources, not from a list kept by hand: each import of a ``bt_manip.<room>`` module
by another room must be an allowed edge.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "bt_manip"

ALLOWED = {
    "framework": {"control"},  # the command contract, its mailbox and the control loop only
    "control": set(),
    "task": set(),
    "sim": {"control", "task"},
    "hardware": {"control"},
    "manipulation": {"control", "task"},
    "episodes": {"framework", "control", "sim", "hardware", "task", "manipulation"},
    "cli": {"framework", "control", "sim", "hardware", "task", "manipulation", "episodes"},
    "testing": {"framework", "control", "sim", "hardware", "task", "manipulation", "episodes"},
}
"""Room -> the rooms it may import. The top-level package (re-exports) and ``bt_manip._moved``
(the old-path table) may be imported by any."""

FRAMEWORK_USES_OF_CONTROL = {"command", "mailbox", "loop", "robot"}
"""The control modules the framework may import: numpy-only contracts, no robot model."""


def _imports(path: Path) -> set[str]:
    modules = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            modules.add(node.module)
        elif isinstance(node, ast.Import):
            modules.update(alias.name for alias in node.names)
    return {m for m in modules if m.startswith("bt_manip.")}


def test_rooms_depend_in_one_direction():
    rooms = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert rooms == set(ALLOWED), f"rooms on disk {sorted(rooms)} != documented {sorted(ALLOWED)}"
    wrong = []
    for path in PACKAGE.rglob("*.py"):
        room = path.relative_to(PACKAGE).parts[0]
        if room not in ALLOWED:
            continue
        for module in _imports(path):
            target = module.split(".")[1]
            if target in (room, "_moved") or target not in ALLOWED and target != "primitives":
                continue
            framework_overreach = (
                room == "framework" and module.split(".")[2] not in FRAMEWORK_USES_OF_CONTROL
            )
            if target == "primitives" or target not in ALLOWED[room] or framework_overreach:
                wrong.append(f"{path.relative_to(PACKAGE.parent)} imports {module}")
    assert not wrong, "\n".join(sorted(wrong))


def test_the_framework_imports_without_the_simulator_or_the_robot_model():
    code = (
        "import sys, bt_manip.framework.build, bt_manip.framework.runner, "
        "bt_manip.framework.validation, bt_manip.framework.realtime_runner\n"
        "heavy = [m for m in ('pybullet', 'pinocchio', 'proxsuite', 'trifinger_simulation') "
        "if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
