"""The primitive registry, fed by the ``bt_manip.primitives`` entry-point group.

Every primitive and condition, stock ones included, is a plugin: a distribution declares it in its
``pyproject.toml``::

    [project.entry-points."bt_manip.primitives"]
    Wiggle = "bt_manip_wiggle.wiggle:Wiggle"

and :meth:`Registry.from_entry_points` finds it through :mod:`importlib.metadata`.

Policy:

* **Lazy.** Discovery lists names and distributions without importing anything; a class is
  imported the first time it is needed (:meth:`Registry.get`), or all at once with
  :meth:`Registry.load_all`.
* **Duplicates fail where they are used.** Two distributions declaring one name are recorded as a
  conflict; looking that name up raises
  :class:`~bt_manip.framework.errors.DuplicatePrimitiveError` naming both, every other name works.
  A :class:`~bt_manip.framework.plugin_selection.PluginSelection` (``--prefer NAME=DIST``,
  ``--plugin-deny DIST``) chooses; nothing is silently shadowed.
* **Broken plugins are loud.** An entry point that fails to import, or that does not give a
  :class:`~bt_manip.framework.primitive.Leaf` subclass whose manifest has the entry point's name,
  raises :class:`~bt_manip.framework.errors.PluginLoadError` with the distribution, the error and
  its traceback; it is never skipped.
* **Autoload can be turned off**: with ``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD=1`` only the stock
  distribution (``bt-manip``) and the distributions named in ``allow`` are read; an unknown name
  that a skipped distribution provides says so.
* **Explicit registration**: :meth:`Registry.register` (also a class decorator) for notebooks,
  tests and in-repo primitives.
"""

from __future__ import annotations

import difflib
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from bt_manip.framework.errors import (
    DuplicatePrimitiveError,
    PluginLoadError,
    UnknownPrimitiveError,
)
from bt_manip.framework.manifest import Manifest
from bt_manip.framework.plugin_selection import (
    AUTOLOAD_ENV,
    STOCK_DISTRIBUTION,
    PluginSelection,
    autoload_disabled,
    distribution_name,
    normalize_distribution,
    select_entry_points,
)

ENTRY_POINT_GROUP = "bt_manip.primitives"
REGISTERED = "<registered>"

__all__ = [
    "AUTOLOAD_ENV",
    "ENTRY_POINT_GROUP",
    "REGISTERED",
    "STOCK_DISTRIBUTION",
    "Entry",
    "Registry",
    "autoload_disabled",
    "default_registry",
    "did_you_mean",
    "normalize_distribution",
]


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """``"did you mean 'X'?"`` for the closest candidate, or an empty string."""
    candidates = list(candidates)
    close = difflib.get_close_matches(word, candidates, n=1, cutoff=0.6)
    if not close:
        lowered = {c.lower(): c for c in candidates}
        if word.lower() in lowered:
            close = [lowered[word.lower()]]
    return f"did you mean {close[0]!r}?" if close else ""


@dataclass
class Entry:
    """One registered name.

    Attributes:
        name: the primitive name used in trees.
        distribution: providing distribution and version (``acme-prims 1.2``), or
            ``<registered>`` for explicit registrations.
        target: entry-point value (``module:attr``) or the class' qualified name.
        loader: imports and returns the class (``None`` once loaded).
        cls: the loaded class, ``None`` until loaded.
    """

    name: str
    distribution: str
    target: str
    loader: Callable[[], Any] | None = None
    cls: type | None = None

    @property
    def loaded(self) -> bool:
        """Whether the class has been imported."""
        return self.cls is not None


class Registry:
    """Names -> primitive / condition classes, loaded lazily.

    Create an empty one for tests (``Registry()``), or one from the installed plugins with
    :meth:`from_entry_points`; :func:`default_registry` caches the latter for the process.
    """

    def __init__(self) -> None:
        self._entries: dict[str, Entry] = {}
        self._conflicts: dict[str, list[Entry]] = {}
        self._left_out: dict[str, list[str]] = {}

    # ------------------------------------------------------------------ filling
    @classmethod
    def from_entry_points(
        cls,
        group: str = ENTRY_POINT_GROUP,
        *,
        autoload: bool | None = None,
        allow: Iterable[str] = (),
        selection: PluginSelection | None = None,
    ) -> Registry:
        """Declare every selected entry point of ``group`` (without importing any).

        Args:
            group: entry-point group.
            autoload: read third-party distributions; default: not when
                ``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD`` is set. The stock distribution is always read.
            allow: distributions read even when autoload is off.
            selection: the full choice (deny, prefer too); replaces ``autoload`` and ``allow``.

        Two distributions declaring one name do not raise here: the name is a conflict, and
        looking it up raises :class:`~bt_manip.framework.errors.DuplicatePrimitiveError`.
        """
        if selection is None:
            selection = PluginSelection(autoload=autoload, allow=tuple(allow))
        selected = select_entry_points(group, selection)
        registry = cls()
        for declaration in selected.declarations:
            registry.declare(
                declaration.name,
                loader=declaration.entry_point.load,
                distribution=declaration.distribution,
                target=declaration.target,
            )
        registry._left_out = selected.left_out
        return registry

    def declare(
        self, name: str, *, loader: Callable[[], Any], distribution: str, target: str
    ) -> None:
        """Declare ``name`` as provided by ``distribution``; ``loader()`` imports the class.

        A name already declared by another distribution becomes a conflict: :meth:`get` and
        :meth:`entry` then raise :class:`~bt_manip.framework.errors.DuplicatePrimitiveError`.
        """
        entry = Entry(name, distribution, target, loader=loader)
        if name in self._conflicts:
            self._conflicts[name].append(entry)
            return
        existing = self._entries.get(name)
        if existing is not None:
            if (
                distribution_name(existing.distribution) == distribution_name(distribution)
                and existing.target == target
            ):
                return  # the same distribution seen twice on sys.path
            self._conflicts[name] = [self._entries.pop(name), entry]
            return
        self._entries[name] = entry

    def register(
        self,
        cls: type | None = None,
        *,
        name: str | None = None,
        distribution: str = REGISTERED,
        replace: bool = False,
    ) -> Any:
        """Register a primitive or condition class explicitly; usable as a decorator.

        Args:
            cls: a :class:`~bt_manip.framework.primitive.Leaf` subclass with a manifest.
            name: registry name; default ``cls.manifest.name`` (they must agree).
            distribution: shown by ``bt-manip primitives``.
            replace: allow replacing an existing name (re-running a notebook cell).

        Raises:
            DuplicatePrimitiveError: the name exists and ``replace`` is False.
            TypeError: ``cls`` is not a valid node class.
        """
        if cls is None:
            return lambda c: self.register(c, name=name, distribution=distribution, replace=replace)
        manifest = _manifest_of(cls)
        if manifest is None:
            raise TypeError(f"{cls!r} is not a Primitive/Condition subclass with a manifest")
        name = name or manifest.name
        if name != manifest.name:
            raise TypeError(f"register name {name!r} differs from manifest name {manifest.name!r}")
        existing = self._entries.get(name)
        if existing is not None and not replace and existing.cls is not cls:
            raise DuplicatePrimitiveError(name, existing.distribution, distribution)
        self._conflicts.pop(name, None)  # an explicit registration settles a conflict
        target = f"{cls.__module__}:{cls.__qualname__}"
        self._entries[name] = Entry(name, distribution, target, cls=cls)
        return cls

    # ------------------------------------------------------------------ queries
    def names(self) -> list[str]:
        """Sorted registered names, conflicting ones included (nothing is imported)."""
        return sorted(set(self._entries) | set(self._conflicts))

    def entries(self) -> list[Entry]:
        """Entries sorted by name, every candidate of a conflict included (nothing is imported)."""
        rows = list(self._entries.values())
        for candidates in self._conflicts.values():
            rows.extend(candidates)
        return sorted(rows, key=lambda e: (e.name, e.distribution))

    def conflicts(self) -> dict[str, list[Entry]]:
        """Names declared by more than one distribution -> their entries."""
        return {name: list(entries) for name, entries in sorted(self._conflicts.items())}

    def __contains__(self, name: object) -> bool:
        return name in self._entries or name in self._conflicts

    def __len__(self) -> int:
        return len(self._entries) + len(self._conflicts)

    def why_missing(self, name: str) -> str:
        """Why ``name`` is not registered although a distribution provides it (or ``""``).

        E.g. ``'Wiggle' is provided by bt-manip-wiggle 0.1.0, but
        BT_MANIP_DISABLE_PLUGIN_AUTOLOAD is set (...)``.
        """
        reasons = self._left_out.get(name)
        if not reasons or name in self:
            return ""
        return f"{name!r} is " + "; ".join(reasons)

    def entry(self, name: str) -> Entry:
        """The entry of ``name``.

        Raises:
            UnknownPrimitiveError: not registered (the message has a did-you-mean, or says
                which distribution provides it and why it was not read).
            DuplicatePrimitiveError: two distributions declare ``name``.
        """
        conflict = self._conflicts.get(name)
        if conflict is not None:
            raise DuplicatePrimitiveError(name, conflict[0].distribution, conflict[1].distribution)
        try:
            return self._entries[name]
        except KeyError:
            hint = self.why_missing(name) or did_you_mean(name, self.names())
            suffix = f"; {hint}" if hint else ""
            raise UnknownPrimitiveError(f"unknown primitive {name!r}{suffix}") from None

    def get(self, name: str) -> type:
        """The class of ``name``, importing its plugin on first use.

        Raises:
            UnknownPrimitiveError: not registered.
            DuplicatePrimitiveError: two distributions declare ``name``.
            PluginLoadError: the plugin failed to import or is not a valid node class.
        """
        entry = self.entry(name)
        if entry.cls is not None:
            return entry.cls
        assert entry.loader is not None
        try:
            obj = entry.loader()
        except Exception as exc:  # noqa: BLE001 - any import problem is reported, with its dist
            raise PluginLoadError(
                name,
                entry.distribution,
                entry.target,
                f"{type(exc).__name__}: {exc}",
                traceback_text="".join(traceback.format_exception(exc)),
            ) from exc
        manifest = _manifest_of(obj)
        if manifest is None:
            raise PluginLoadError(
                name,
                entry.distribution,
                entry.target,
                f"{obj!r} is not a bt_manip Primitive or Condition subclass with a manifest",
            )
        if manifest.name != name:
            raise PluginLoadError(
                name,
                entry.distribution,
                entry.target,
                f"entry point name {name!r} differs from the class' manifest name "
                f"{manifest.name!r}",
            )
        entry.cls = obj
        entry.loader = None
        return obj

    def manifest(self, name: str) -> Manifest:
        """The manifest of ``name`` (imports the plugin)."""
        return self.get(name).manifest

    def load_all(self) -> list[PluginLoadError]:
        """Import every plugin without a conflict; return the load errors (empty when all
        loaded)."""
        errors = []
        for name in sorted(self._entries):
            try:
                self.get(name)
            except PluginLoadError as exc:
                errors.append(exc)
        return errors


def _manifest_of(obj: Any) -> Manifest | None:
    from bt_manip.framework.primitive import Leaf

    if isinstance(obj, type) and issubclass(obj, Leaf):
        manifest = obj.__dict__.get("manifest")
        if isinstance(manifest, Manifest):
            return manifest
    return None


@lru_cache(maxsize=1)
def default_registry() -> Registry:
    """The process-wide registry of installed plugins (built once, on first use)."""
    return Registry.from_entry_points()
