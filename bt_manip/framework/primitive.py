"""Primitive and Condition base classes: py_trees behaviours with a manifest and a safe lifecycle.

Write a primitive by subclassing :class:`Primitive`, giving it a class-level
:class:`~bt_manip.framework.manifest.Manifest` and overriding the hooks you need:

========================  ===================================  ==================================
hook                      when it is called                    what goes there
========================  ===================================  ==================================
``on_start()``            first tick after (re)start           plan, read inputs, set a command
``on_running()``          every tick, the first one included   check progress, return a Status
``on_halted()``           preempted while RUNNING              stop own work (the base then holds)
========================  ===================================  ==================================

They map onto py_trees' ``initialise`` / ``update`` / ``terminate(INVALID)``. The base class
wraps all three: an exception becomes a :class:`~bt_manip.framework.errors.NodeExecutionError` that
names the
node path, is handed to the runner (``context.report_error``) and turns the node's status into
FAILURE with reason ``exception``.

Safety: a primitive that fails, raises or is halted while it owns the fingertip command has that
command replaced by :meth:`Primitive.safe_command` (default: hold the current tip positions with
zero force); stale contact forces never outlive the node that set them. A primitive that SUCCEEDS
keeps its last command (a successful grasp must keep squeezing) until the next node sets one.

A :class:`Condition` is declared and registered the same way; it implements ``check() -> bool``
and never touches the fingertip command.
"""

from __future__ import annotations

import contextlib
import traceback
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import py_trees
from py_trees.common import Access, Status

from bt_manip.control.command import FingertipCommand, HoldPosition
from bt_manip.framework.context import Context
from bt_manip.framework.errors import NodeExecutionError
from bt_manip.framework.manifest import CONDITION_FALSE, Manifest, blackboard_reference

#: Blackboard key where every node records its latest failure (a :class:`Failure`).
LAST_FAILURE_KEY = "last_failure"


@dataclass(frozen=True)
class Failure:
    """Why a node failed.

    Attributes:
        reason: enum-like string from the node's manifest, e.g. ``no_grasp``.
        message: human-readable detail.
        node_path: path of the failing node.
        sim_time_s: simulation time of the failure [s] (``None`` without a clock).
    """

    reason: str
    message: str = ""
    node_path: str = ""
    sim_time_s: float | None = None


def _raise(error: Exception) -> None:
    raise error


class Params(Mapping[str, Any]):
    """Read-only parameter values, by attribute (``self.params.height_m``) or key."""

    def __init__(self, values: Mapping[str, Any]) -> None:
        self._values = dict(values)

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["_values"][name]
        except KeyError:
            raise AttributeError(f"no parameter {name!r}") from None

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"Params({self._values!r})"


class Leaf(py_trees.behaviour.Behaviour):
    """Common base of :class:`Primitive` and :class:`Condition` (do not subclass directly).

    Args:
        name: display name; default the manifest name.
        params: parameter values; omitted ones take their manifest defaults. Values may be
            ``"{key}"`` blackboard references, resolved each time the node starts.
        context: the run context; may be ``None`` only for display (ticking needs it).
        node_path: ``/``-separated path in the tree (set by the builder), default ``name``.
        blackboard_namespace: namespace of the tree's blackboard keys, e.g. ``/level1``.

    Raises:
        ValueError: a parameter is unknown, missing or of the wrong type / range.
    """

    manifest: ClassVar[Manifest]
    kind: ClassVar[str] = "action"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        manifest = cls.__dict__.get("manifest")
        if manifest is None:
            return
        if not isinstance(manifest, Manifest):
            raise TypeError(f"{cls.__qualname__}.manifest must be a Manifest")
        if manifest.kind != cls.kind:
            cls.manifest = manifest.with_kind(cls.kind)

    def __init__(
        self,
        name: str | None = None,
        *,
        params: Mapping[str, Any] | None = None,
        context: Context | None = None,
        node_path: str | None = None,
        blackboard_namespace: str = "/",
    ) -> None:
        manifest = type(self).__dict__.get("manifest") or getattr(type(self), "manifest", None)
        if not isinstance(manifest, Manifest):
            raise TypeError(f"{type(self).__qualname__} has no manifest")
        super().__init__(name or manifest.name)
        self.context = context
        self.node_path = node_path or self.name
        self._raw_params = self._checked_params(dict(params or {}))
        self.params = Params(
            {k: v for k, v in self._raw_params.items() if blackboard_reference(v) is None}
        )
        self.failure: Failure | None = None
        self.error: NodeExecutionError | None = None
        self.start_count = 0
        self._crashed = False
        self.blackboard = self.attach_blackboard_client(
            name=self.node_path, namespace=blackboard_namespace
        )
        for key in manifest.reads + manifest.reads_optional:
            self.blackboard.register_key(key, access=Access.READ)
        for key in manifest.writes:
            self.blackboard.register_key(key, access=Access.WRITE)
        for value in self._raw_params.values():
            key = blackboard_reference(value)
            if key is not None and key not in manifest.writes:
                self.blackboard.register_key(key, access=Access.READ)
        self.blackboard.register_key(LAST_FAILURE_KEY, access=Access.WRITE)

    # ------------------------------------------------------------------ parameters
    def _checked_params(self, given: dict[str, Any]) -> dict[str, Any]:
        manifest = self.manifest
        unknown = sorted(set(given) - {p.name for p in manifest.params})
        if unknown:
            raise ValueError(f"{manifest.name}: unknown parameter(s) {', '.join(unknown)}")
        values: dict[str, Any] = {}
        for param in manifest.params:
            if param.name not in given:
                if param.required:
                    raise ValueError(f"{manifest.name}: missing required parameter {param.name!r}")
                values[param.name] = param.default
                continue
            problem = param.check(given[param.name])
            if problem:
                raise ValueError(f"{manifest.name}: parameter {param.name!r} {problem}")
            values[param.name] = param.coerce(given[param.name])
        return values

    def _resolve_params(self) -> None:
        values = {}
        for name, value in self._raw_params.items():
            key = blackboard_reference(value)
            if key is None:
                values[name] = value
                continue
            try:
                resolved = self.blackboard.get(key)
            except KeyError as exc:
                raise RuntimeError(
                    f"parameter {name!r} refers to blackboard key {key!r}, which has no value"
                ) from exc
            # Values from the blackboard may be rich objects (a goal pose); only plain values that
            # pass the parameter's check are normalised, the rest is handed over as is.
            param = self.manifest.param(name)
            if param is not None and param.check(resolved) is None:
                resolved = param.coerce(resolved)
            values[name] = resolved
        self.params = Params(values)

    # ------------------------------------------------------------------ helpers for subclasses
    def now(self) -> float:
        """Simulation time [s] from the context clock."""
        return self._require_context().now()

    def read(self, key: str, default: Any = None) -> Any:
        """Blackboard value of ``key``, ``default`` when it has none yet.

        ``key`` must be declared in the manifest's ``reads``, ``reads_optional`` or ``writes``
        (py_trees raises otherwise: a node cannot read what its manifest does not declare).
        """
        if not (
            self.blackboard.is_registered(key, Access.READ)
            or self.blackboard.is_registered(key, Access.WRITE)
        ):
            raise KeyError(f"{self.manifest.name}: blackboard key {key!r} is not in its manifest")
        try:
            return self.blackboard.get(key)
        except KeyError:
            return default

    def write(self, key: str, value: Any) -> None:
        """Write ``value`` to blackboard ``key`` (must be in the manifest's ``writes``)."""
        self.blackboard.set(key, value, overwrite=True)

    def fail(self, reason: str, message: str = "") -> Status:
        """Record a failure and return FAILURE; ``reason`` must be in the manifest.

        Raises:
            ValueError: ``reason`` is not declared in the manifest's failure reasons.
        """
        if reason not in self.manifest.all_failure_reasons:
            raise ValueError(
                f"{self.manifest.name}: failure reason {reason!r} is not declared; "
                f"declared: {', '.join(self.manifest.all_failure_reasons)}"
            )
        now = self.context.now() if self.context is not None else None
        self.failure = Failure(reason, message, self.node_path, now)
        self.feedback_message = f"{reason}: {message}" if message else reason
        return Status.FAILURE

    # ------------------------------------------------------------------ user hooks
    def on_start(self) -> None:
        """Called on the first tick after a (re)start, before ``on_running``."""

    def on_running(self) -> Status:
        """Called every tick while the node runs; return RUNNING, SUCCESS or FAILURE."""
        raise NotImplementedError

    def on_halted(self) -> None:
        """Called when the node is preempted while RUNNING (must be idempotent)."""

    # ------------------------------------------------------------------ py_trees mapping
    def _require_context(self) -> Context:
        if self.context is None:
            raise RuntimeError(f"[{self.node_path}] has no context: build the tree with one")
        return self.context

    def _guard(self, hook: str, call: Any) -> tuple[bool, Any]:
        """Run a user hook; on exception report it to the runner and return (False, None)."""
        try:
            return True, call()
        except Exception as exc:  # noqa: BLE001 - every hook error is reported, never lost
            now = self.context.now() if self.context is not None else None
            error = NodeExecutionError(self.node_path, hook, now, exc, traceback.format_exc())
            error.__cause__ = exc
            self.error = error
            self._crashed = True
            self.failure = Failure("exception", str(error), self.node_path, now)
            self.feedback_message = f"exception: {type(exc).__name__}: {exc}"
            if self.context is None:
                raise error from exc
            self.context.report_error(error)
            return False, None

    def initialise(self) -> None:
        self.start_count += 1
        self.failure = None
        self.error = None
        self._crashed = False
        self.feedback_message = ""
        self._require_context()
        ok, _ = self._guard("on_start", self._resolve_params)
        if ok:
            self._guard("on_start", self.on_start)

    def update(self) -> Status:
        if self._crashed:
            return Status.FAILURE
        ok, status = self._guard("on_running", self.on_running)
        if not ok:
            return Status.FAILURE
        if not isinstance(status, Status) or status == Status.INVALID:
            self._guard(
                "on_running",
                lambda: _raise(TypeError(f"on_running() must return a Status, got {status!r}")),
            )
            return Status.FAILURE
        if status == Status.FAILURE and self.failure is None:
            self.fail("unspecified")
        return status

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.status == Status.RUNNING:
            self._guard("on_halted", self.on_halted)
        if new_status == Status.FAILURE and self.failure is not None and self.context is not None:
            # blackboard problems must not mask the failure itself
            with contextlib.suppress(Exception):
                self.blackboard.set(LAST_FAILURE_KEY, self.failure, overwrite=True)
        self._after_stop(new_status)

    def _after_stop(self, new_status: Status) -> None:
        """Hook for subclasses run after termination (the safe stop of primitives)."""


class Primitive(Leaf):
    """A node that acts: it commands the fingertips through ``context``.

    Subclasses set ``manifest`` and override ``on_start`` / ``on_running`` / ``on_halted``.
    Use :meth:`command` to set what the controller tracks; override :meth:`safe_command` for a
    safe stop other than holding the current tip positions (e.g. a retreat trajectory).
    """

    kind: ClassVar[str] = "action"

    def command(self, command: FingertipCommand) -> None:
        """Make ``command`` the one the 1 kHz loop tracks (this node becomes its owner)."""
        self._require_context().set_command(command, owner=self)

    def safe_command(self) -> FingertipCommand:
        """Command used when this node stops without success: hold the current tips, no force."""
        return HoldPosition(self._require_context().tip_positions())

    @property
    def owns_command(self) -> bool:
        """Whether the command being tracked is this node's."""
        return self.context is not None and self.context.command_owner is self

    def _after_stop(self, new_status: Status) -> None:
        if new_status == Status.SUCCESS or not self.owns_command:
            return
        context = self._require_context()
        ok, command = self._guard("on_halted", self.safe_command)
        if ok and isinstance(command, FingertipCommand):
            context.set_command(command, owner=None)
            return
        try:
            context.hold_current_tips(owner=None)
        except Exception as exc:  # noqa: BLE001 - last resort: never keep stale forces
            context.command = None
            context.command_owner = None
            context.report_error(NodeExecutionError(self.node_path, "safe_command", None, exc))


class Condition(Leaf):
    """A node that checks: SUCCESS when :meth:`check` is true, FAILURE otherwise.

    ``check`` may call :meth:`fail` to give a specific reason before returning False; otherwise
    the failure reason is the manifest's first declared reason (or ``condition_false``).
    A check that waits for a result computed elsewhere (a planning job) returns
    ``Status.RUNNING``: not decided yet, the node is RUNNING and is checked again on the next
    tick.
    Conditions never touch the fingertip command.
    """

    kind: ClassVar[str] = "condition"

    def check(self) -> bool | Status:
        """Return whether the condition holds now (``Status.RUNNING``: not decided yet)."""
        raise NotImplementedError

    def on_running(self) -> Status:
        self.failure = None
        verdict = self.check()
        if verdict is Status.RUNNING:
            return Status.RUNNING
        if isinstance(verdict, Status):
            raise TypeError(f"check() may return True, False or Status.RUNNING, got {verdict}")
        if verdict:
            self.feedback_message = ""
            return Status.SUCCESS
        if self.failure is None:
            reasons = self.manifest.failure_reasons
            self.fail(reasons[0] if reasons else CONDITION_FALSE)
        return Status.FAILURE


__all__ = ["Condition", "Failure", "LAST_FAILURE_KEY", "Leaf", "Params", "Primitive"]
