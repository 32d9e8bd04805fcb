"""Manifests: what a primitive or condition is, readable from its class without instantiating it.

A manifest lists a node's name, a one-line summary, its typed parameters (type, units, default,
bounds), the blackboard keys it reads and writes, the resources it commands (``fingers``) and the
failure reasons it may report. Validation checks tree files against manifests before anything
runs; ``bt-manip describe NAME`` prints one.

Example::

    manifest = Manifest(
        name="Lift",
        summary="Raise the grasped object straight up.",
        params=(Param("height_m", float, "lift height", default=0.05, units="m",
                      bounds=(0.0, 0.15)),),
        reads=("grasp",),
        failure_reasons=("no_grasp",),
    )
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

#: Parameter names a tree file uses for structure; no parameter may take them.
RESERVED_KEYS = frozenset({"name", "child", "children"})

#: Failure reasons every node may report without declaring them: ``exception`` (a hook raised)
#: and ``unspecified`` (a hook returned FAILURE without calling ``fail``).
FRAMEWORK_FAILURE_REASONS = ("exception", "unspecified")

#: Default failure reason of a condition whose check is false and that declared no reason.
CONDITION_FALSE = "condition_false"

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*$")
_REFERENCE = re.compile(r"^\{([A-Za-z_][A-Za-z0-9_/]*)\}$")

PARAM_TYPES: dict[type, str] = {float: "float", int: "int", bool: "bool", str: "str"}


class _Required:
    """Sentinel for parameters without a default."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


def blackboard_reference(value: Any) -> str | None:
    """Return the key of a ``"{key}"`` blackboard reference, or ``None`` if ``value`` is not one."""
    if isinstance(value, str):
        match = _REFERENCE.match(value.strip())
        if match:
            return match.group(1)
    return None


@dataclass(frozen=True)
class Param:
    """One typed parameter of a node.

    Attributes:
        name: identifier used in tree files and the builder, e.g. ``normal_force_n``.
        type: ``float``, ``int``, ``bool`` or ``str``; with ``length`` a fixed-length vector
            of that element type (e.g. a position (3,) in metres).
        summary: one line saying what it does.
        default: the value when omitted, or :data:`REQUIRED`.
        units: SI units as text (``m``, ``rad``, ``N``, ``s``, ``m/s``), empty when unitless.
        bounds: inclusive ``(low, high)`` for numbers (``None`` for an open side).
        choices: allowed values for ``str`` parameters.
        length: vector length, ``None`` for scalars.
        bindable: whether a ``"{key}"`` blackboard reference may stand for the value.
    """

    name: str
    type: type
    summary: str = ""
    default: Any = REQUIRED
    units: str = ""
    bounds: tuple[float | None, float | None] | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None
    bindable: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _IDENTIFIER.match(self.name):
            raise TypeError(f"Param.name must be an identifier, got {self.name!r}")
        if self.name in RESERVED_KEYS:
            raise TypeError(f"Param.name {self.name!r} is reserved for tree structure")
        if self.type not in PARAM_TYPES:
            raise TypeError(
                f"Param {self.name!r}: type must be one of float, int, bool, str, got {self.type!r}"
            )
        if self.choices is not None:
            object.__setattr__(self, "choices", tuple(self.choices))
        if self.default is not REQUIRED:
            problem = self.check(self.default)
            if problem:
                raise TypeError(f"Param {self.name!r}: default {self.default!r} {problem}")

    @property
    def required(self) -> bool:
        """Whether a tree must give this parameter."""
        return self.default is REQUIRED

    @property
    def type_name(self) -> str:
        """Human-readable type, e.g. ``float`` or ``float[3]``."""
        base = PARAM_TYPES[self.type]
        return base if self.length is None else f"{base}[{self.length}]"

    def _check_scalar(self, value: Any) -> str | None:
        if self.type is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                return f"must be a number, got {type(value).__name__} {value!r}"
        elif self.type is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f"must be an integer, got {type(value).__name__} {value!r}"
        elif not isinstance(value, self.type):
            return f"must be {PARAM_TYPES[self.type]}, got {type(value).__name__} {value!r}"
        if self.bounds is not None and self.type in (float, int):
            low, high = self.bounds
            if value != value:  # NaN
                return "must not be NaN"
            if (low is not None and value < low) or (high is not None and value > high):
                lo = "-inf" if low is None else f"{low:g}"
                hi = "inf" if high is None else f"{high:g}"
                unit = f" {self.units}" if self.units else ""
                return f"= {value!r} is out of range [{lo}, {hi}]{unit}"
        if self.choices is not None and value not in self.choices:
            return f"= {value!r} is not one of {', '.join(map(repr, self.choices))}"
        return None

    def check(self, value: Any) -> str | None:
        """Return why ``value`` is not acceptable (a phrase), or ``None`` if it is.

        Blackboard references are accepted here when ``bindable``; their keys are checked by
        validation, and their values when the node starts.
        """
        if self.bindable and blackboard_reference(value) is not None:
            return None
        if self.length is None:
            return self._check_scalar(value)
        if isinstance(value, str) or not isinstance(value, Sequence):
            return f"must be a list of {self.length} {PARAM_TYPES[self.type]}s, got {value!r}"
        if len(value) != self.length:
            return f"must have {self.length} elements, got {len(value)}"
        for index, element in enumerate(value):
            problem = self._check_scalar(element)
            if problem:
                return f"element {index} {problem}"
        return None

    def coerce(self, value: Any) -> Any:
        """Return ``value`` in canonical form (ints widened to float, vectors as tuples)."""
        if self.length is not None and not isinstance(value, str):
            return tuple(float(v) if self.type is float else v for v in value)
        if self.type is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        return value

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "name": self.name,
            "type": self.type_name,
            "summary": self.summary,
            "required": self.required,
            "default": None if self.required else self.default,
            "units": self.units,
            "bounds": list(self.bounds) if self.bounds else None,
            "choices": list(self.choices) if self.choices else None,
            "bindable": self.bindable,
        }


def _default_resources(kind: str) -> tuple[str, ...]:
    """Actions command the fingers; conditions command nothing."""
    return ("fingers",) if kind == "action" else ()


@dataclass(frozen=True)
class Manifest:
    """The static description of a primitive or condition.

    Attributes:
        name: registry name used in tree files, e.g. ``Grasp`` or ``acme.PinchGrasp``.
        summary: one line.
        params: typed parameters.
        reads: blackboard keys the node reads (e.g. ``object_pose``); validation requires that
            the runner or another node of the tree writes each.
        writes: blackboard keys the node writes (e.g. ``grasp``).
        failure_reasons: enum-like strings it may fail with, e.g. ``no_grasp``.
        resources: what it commands; actions own ``("fingers",)``, conditions nothing. Two
            children of a ``Parallel`` may not share a resource.
        kind: ``action`` or ``condition``; set by the base class.
        version: the node's own version string.
        reads_optional: blackboard keys the node reads when they are there and does without
            otherwise (e.g. Reposition's ``carry_orientation``, written by Grasp when present);
            validation does not require a writer. Disjoint from ``reads``.
    """

    name: str
    summary: str
    params: tuple[Param, ...] = ()
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()
    failure_reasons: tuple[str, ...] = ()
    resources: tuple[str, ...] | None = None
    kind: str = "action"
    version: str = "1"
    reads_optional: tuple[str, ...] = ()
    _by_name: Mapping[str, Param] = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _IDENTIFIER.match(self.name):
            raise TypeError(f"Manifest.name must be an identifier, got {self.name!r}")
        if not isinstance(self.summary, str) or not self.summary.strip():
            raise TypeError(f"Manifest {self.name!r}: summary must be a non-empty string")
        if self.kind not in ("action", "condition"):
            raise TypeError(f"Manifest {self.name!r}: kind must be 'action' or 'condition'")
        for attribute in ("params", "reads", "writes", "failure_reasons", "reads_optional"):
            object.__setattr__(self, attribute, tuple(getattr(self, attribute)))
        if self.resources is None:
            object.__setattr__(self, "resources", _default_resources(self.kind))
        object.__setattr__(self, "resources", tuple(self.resources))
        names = [param.name for param in self.params]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise TypeError(f"Manifest {self.name!r}: duplicate parameters {duplicates}")
        for key in self.reads + self.reads_optional + self.writes:
            if not _IDENTIFIER.match(key):
                raise TypeError(f"Manifest {self.name!r}: bad blackboard key {key!r}")
        both = sorted(set(self.reads) & set(self.reads_optional))
        if both:
            raise TypeError(
                f"Manifest {self.name!r}: keys {both} are in both reads and reads_optional"
            )
        object.__setattr__(self, "_by_name", {param.name: param for param in self.params})

    def param(self, name: str) -> Param | None:
        """The parameter called ``name``, or ``None``."""
        return self._by_name.get(name)

    @property
    def all_failure_reasons(self) -> tuple[str, ...]:
        """Declared reasons plus the framework's (``exception``, ``unspecified``, and
        ``condition_false`` for conditions)."""
        extra = FRAMEWORK_FAILURE_REASONS + ((CONDITION_FALSE,) if self.kind == "condition" else ())
        return self.failure_reasons + tuple(r for r in extra if r not in self.failure_reasons)

    def with_kind(self, kind: str) -> Manifest:
        """Return a copy of this manifest with ``kind`` replaced (resources re-derived)."""
        return Manifest(
            name=self.name,
            summary=self.summary,
            params=self.params,
            reads=self.reads,
            writes=self.writes,
            failure_reasons=self.failure_reasons,
            # resources derived from the old kind are re-derived for the new one
            resources=None if self.resources == _default_resources(self.kind) else self.resources,
            kind=kind,
            version=self.version,
            reads_optional=self.reads_optional,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (what ``bt-manip describe --json`` prints)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "version": self.version,
            "summary": self.summary,
            "params": [param.to_dict() for param in self.params],
            "reads": list(self.reads),
            "reads_optional": list(self.reads_optional),
            "writes": list(self.writes),
            "resources": list(self.resources or ()),
            "failure_reasons": list(self.all_failure_reasons),
        }

    def describe(self) -> str:
        """Multi-line human-readable description."""
        lines = [f"{self.name} ({self.kind}, version {self.version})", f"  {self.summary}"]
        if self.params:
            lines.append("  parameters:")
            for p in self.params:
                default = "required" if p.required else f"default {p.default!r}"
                extras = [p.type_name, default]
                if p.units:
                    extras.append(p.units)
                if p.bounds:
                    lo, hi = p.bounds
                    extras.append(
                        f"in [{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
                    )
                if p.choices:
                    extras.append("one of " + "|".join(p.choices))
                lines.append(f"    {p.name} ({', '.join(extras)}): {p.summary}".rstrip(": "))
        else:
            lines.append("  parameters: none")
        lines.append(f"  reads: {', '.join(self.reads) or '-'}")
        if self.reads_optional:
            lines.append(f"  reads if present: {', '.join(self.reads_optional)}")
        lines.append(f"  writes: {', '.join(self.writes) or '-'}")
        lines.append(f"  resources: {', '.join(self.resources or ()) or '-'}")
        lines.append(f"  failure reasons: {', '.join(self.all_failure_reasons)}")
        return "\n".join(lines)
