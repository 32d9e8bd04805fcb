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
* **Duplicates are errors.** Two distributions claiming one name raise
  :class:`~bt_manip.framework.errors.DuplicatePrimitiveError` naming both; nothing is silently
  shadowed.
* **Broken plugins are loud.** An entry point that fails to import, or that does not give a
  :class:`~bt_manip.framework.primitive.Leaf` subclass whose manifest has the entry point's name,
  raises
  :class:`~bt_manip.framework.errors.PluginLoadError` with the distribution and the error; it is
  never
  skipped.
* **Autoload can be turned off**: with ``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD=1`` only the stock
  distribution (``bt-manip``) and the distributions named in ``allow`` are read.
* **Explicit registration**: :meth:`Registry.register` (also a class decorator) for notebooks,
  tests and in-repo primitives.
"""

from __future__ import annotations

import difflib
import importlib.metadata as metadata
import os
import re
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

ENTRY_POINT_GROUP = "bt_manip.primitives"
AUTOLOAD_ENV = "BT_MANIP_DISABLE_PLUGIN_AUTOLOAD"
STOCK_DISTRIBUTION = "bt-manip"
REGISTERED = "<registered>"


def normalize_distribution(name: str) -> str:
    """PEP 503 normalised distribution name (``Bt_Manip`` -> ``bt-manip``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def autoload_disabled() -> bool:
    """Whether ``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD`` asks to skip third-party plugins."""
    return os.environ.get(AUTOLOAD_ENV, "").strip().lower() not in ("", "0", "false", "no")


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

    # ------------------------------------------------------------------ filling
    @classmethod
    def from_entry_points(
        cls,
        group: str = ENTRY_POINT_GROUP,
        *,
        autoload: bool | None = None,
        allow: Iterable[str] = (),
    ) -> Registry:
        """Declare every entry point of ``group`` (without importing any).

        Args:
            group: entry-point group.
            autoload: read third-party distributions; default: not when
                ``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD`` is set. The stock distribution is always read.
            allow: distributions read even when autoload is off.

        Raises:
            DuplicatePrimitiveError: two distributions declare the same name.
        """
        if autoload is None:
            autoload = not autoload_disabled()
        allowed = {normalize_distribution(STOCK_DISTRIBUTION)} | {
            normalize_distribution(a) for a in allow
        }
        registry = cls()
        for entry_point in sorted(
            metadata.entry_points(group=group), key=lambda ep: (ep.name, ep.value)
        ):
            dist = getattr(entry_point, "dist", None)
            dist_name = dist.metadata["Name"] if dist is not None else "<unknown distribution>"
            if not autoload and normalize_distribution(dist_name) not in allowed:
                continue
            version = f" {dist.version}" if dist is not None else ""
            registry.declare(
                entry_point.name,
                loader=entry_point.load,
                distribution=f"{dist_name}{version}",
                target=entry_point.value,
            )
        return registry

    def declare(
        self, name: str, *, loader: Callable[[], Any], distribution: str, target: str
    ) -> None:
        """Declare ``name`` as provided by ``distribution``; ``loader()`` imports the class.

        Raises:
            DuplicatePrimitiveError: ``name`` is already declared by another distribution.
        """
        existing = self._entries.get(name)
        if existing is not None:
            same_dist = normalize_distribution(existing.distribution.split(" ")[0]) == (
                normalize_distribution(distribution.split(" ")[0])
            )
            if same_dist and existing.target == target:
                return  # the same distribution seen twice on sys.path
            raise DuplicatePrimitiveError(name, existing.distribution, distribution)
        self._entries[name] = Entry(name, distribution, target, loader=loader)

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
        target = f"{cls.__module__}:{cls.__qualname__}"
        self._entries[name] = Entry(name, distribution, target, cls=cls)
        return cls

    def unregister(self, name: str) -> None:
        """Remove ``name`` (no error if absent)."""
        self._entries.pop(name, None)

    # ------------------------------------------------------------------ queries
    def names(self) -> list[str]:
        """Sorted registered names (nothing is imported)."""
        return sorted(self._entries)

    def entries(self) -> list[Entry]:
        """Entries sorted by name (nothing is imported)."""
        return [self._entries[n] for n in self.names()]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def entry(self, name: str) -> Entry:
        """The entry of ``name``.

        Raises:
            UnknownPrimitiveError: not registered (the message has a did-you-mean).
        """
        try:
            return self._entries[name]
        except KeyError:
            hint = did_you_mean(name, self._entries)
            suffix = f"; {hint}" if hint else ""
            raise UnknownPrimitiveError(f"unknown primitive {name!r}{suffix}") from None

    def get(self, name: str) -> type:
        """The class of ``name``, importing its plugin on first use.

        Raises:
            UnknownPrimitiveError: not registered.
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
                name, entry.distribution, entry.target, f"{type(exc).__name__}: {exc}"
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
        """Import every plugin; return the load errors (empty when all loaded)."""
        errors = []
        for name in self.names():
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
