"""Which installed distributions' entry points are read, and which one wins a shared name.

Both entry-point groups of bt_manip (``bt_manip.primitives`` and ``bt_manip.trees``) are read
through :func:`select_entry_points` with a :class:`PluginSelection`:

* **autoload** (default: on unless ``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD`` is set): read every
  distribution; when off, only the stock distribution (``bt-manip``) and those in ``allow``;
* **deny**: distributions never read (``bt-manip --plugin-deny DIST``);
* **prefer**: ``name -> distribution``; when several distributions declare ``name``, only the
  preferred one's declaration is kept (``bt-manip --prefer NAME=DIST``).

Names left with declarations from two distributions are *conflicts*: the registry and the tree
catalogue keep them and raise, naming both distributions, only when that name is looked up, so a
conflict breaks only the trees that use the name. Names whose every declaration was left out
are remembered with the reason, so that an ``unknown`` error can say why.
"""

from __future__ import annotations

import importlib.metadata as metadata
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

AUTOLOAD_ENV = "BT_MANIP_DISABLE_PLUGIN_AUTOLOAD"
STOCK_DISTRIBUTION = "bt-manip"


def normalize_distribution(name: str) -> str:
    """PEP 503 normalised distribution name (``Bt_Manip`` -> ``bt-manip``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def distribution_name(label: str) -> str:
    """The normalised name of a ``"name version"`` label (``acme-prims 1.2`` -> ``acme-prims``)."""
    return normalize_distribution(label.split(" ")[0])


def autoload_disabled() -> bool:
    """Whether ``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD`` asks to skip third-party plugins."""
    return os.environ.get(AUTOLOAD_ENV, "").strip().lower() not in ("", "0", "false", "no")


@dataclass(frozen=True)
class PluginSelection:
    """Which distributions are read and who wins a shared name.

    Attributes:
        autoload: read third-party distributions; ``None``: not when
            ``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD`` is set. The stock distribution is always read.
        allow: distributions read even when autoload is off.
        deny: distributions never read.
        prefer: name -> distribution whose declaration of that name wins.
    """

    autoload: bool | None = None
    allow: tuple[str, ...] = ()
    deny: tuple[str, ...] = ()
    prefer: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "allow", tuple(normalize_distribution(a) for a in self.allow))
        object.__setattr__(self, "deny", tuple(normalize_distribution(d) for d in self.deny))
        object.__setattr__(
            self, "prefer", {n: normalize_distribution(d) for n, d in dict(self.prefer).items()}
        )

    @property
    def autoloads(self) -> bool:
        """Whether third-party distributions are read (``autoload`` or the environment)."""
        return not autoload_disabled() if self.autoload is None else self.autoload

    def exclusion(self, distribution: str) -> str | None:
        """Why ``distribution`` (a name) is not read, or ``None`` when it is."""
        name = normalize_distribution(distribution)
        if name in self.deny:
            return "it is denied (--plugin-deny)"
        allowed = name == STOCK_DISTRIBUTION or name in self.allow
        if not allowed and not self.autoloads:
            why = f"{AUTOLOAD_ENV} is set" if self.autoload is None else "autoload is off"
            return f"{why} (unset it, or pass --plugin-allow {name})"
        return None


@dataclass(frozen=True)
class Declaration:
    """One kept entry point.

    Attributes:
        name: the entry-point name (a primitive or tree name).
        distribution: providing distribution and version, e.g. ``acme-prims 1.2``.
        target: the entry-point value, e.g. ``acme_prims.grasp:PinchGrasp``.
        entry_point: the :class:`importlib.metadata.EntryPoint` itself.
    """

    name: str
    distribution: str
    target: str
    entry_point: metadata.EntryPoint


@dataclass
class Selected:
    """What :func:`select_entry_points` kept and why other declarations were left out.

    Attributes:
        declarations: kept declarations, sorted by name and target.
        left_out: name -> reasons, for names of which no declaration was kept.
    """

    declarations: list[Declaration]
    left_out: dict[str, list[str]]


def _label(entry_point: metadata.EntryPoint) -> str:
    dist = getattr(entry_point, "dist", None)
    if dist is None:
        return "<unknown distribution>"
    return f"{dist.metadata['Name']} {dist.version}"


def select_entry_points(
    group: str,
    selection: PluginSelection | None = None,
    entry_points: Iterable[metadata.EntryPoint] | None = None,
) -> Selected:
    """The declarations of ``group`` that ``selection`` keeps (nothing is imported).

    Args:
        group: entry-point group.
        selection: default :class:`PluginSelection()` (autoload from the environment).
        entry_points: the candidates; default the installed ones of ``group``.
    """
    selection = selection or PluginSelection()
    if entry_points is None:
        entry_points = metadata.entry_points(group=group)
    by_name: dict[str, list[Declaration]] = {}
    left_out: dict[str, list[str]] = {}
    for entry_point in sorted(entry_points, key=lambda ep: (ep.name, ep.value)):
        label = _label(entry_point)
        why = selection.exclusion(label.split(" ")[0])
        if why is not None:
            left_out.setdefault(entry_point.name, []).append(f"provided by {label}, but {why}")
            continue
        declaration = Declaration(entry_point.name, label, entry_point.value, entry_point)
        by_name.setdefault(entry_point.name, []).append(declaration)
    kept: list[Declaration] = []
    for name, declarations in by_name.items():
        preferred = selection.prefer.get(name)
        if preferred is not None:
            chosen = [d for d in declarations if distribution_name(d.distribution) == preferred]
            if not chosen:
                offered = ", ".join(d.distribution for d in declarations)
                left_out.setdefault(name, []).append(
                    f"--prefer {name}={preferred} names no distribution that provides it "
                    f"(provided by {offered})"
                )
                continue
            declarations = chosen
        kept.extend(declarations)
    for declaration in kept:
        left_out.pop(declaration.name, None)
    return Selected(sorted(kept, key=lambda d: (d.name, d.target)), left_out)
