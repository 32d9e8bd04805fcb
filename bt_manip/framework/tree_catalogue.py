"""Named trees, fed by the ``bt_manip.trees`` entry-point group: ``--tree NAME`` and
``bt-manip trees``.

A distribution ships a tree by declaring it in its ``pyproject.toml``; the value is either a YAML
file inside a package (``package:file.yaml``, the file is package data) or a callable that takes
no arguments and returns a :class:`~bt_manip.framework.spec.TreeSpec` (``module:function``)::

    [project.entry-points."bt_manip.trees"]
    level1 = "bt_manip.trees:level1.yaml"          # a YAML resource of package bt_manip.trees
    wiggle = "bt_manip_wiggle:wiggle.yaml"
    pinch_demo = "acme_prims.trees:pinch_demo"     # acme_prims.trees.pinch_demo() -> TreeSpec

The stock trees ``level1`` ... ``level4`` are declared this way by ``bt-manip`` itself. The same
:class:`~bt_manip.framework.plugin_selection.PluginSelection` as for primitives applies
(``BT_MANIP_DISABLE_PLUGIN_AUTOLOAD``, ``--plugin-deny``, ``--prefer``), and a name two
distributions declare fails only when it is looked up. Nothing is imported or read until a tree
is loaded.

:func:`load_tree` takes what users pass as ``--tree``: a :class:`TreeSpec` (returned as is), an
existing file, or a name from the catalogue.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.resources
import os
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from bt_manip.framework.errors import DuplicatePrimitiveError, Issue, TreeFileError
from bt_manip.framework.plugin_selection import (
    PluginSelection,
    distribution_name,
    select_entry_points,
)
from bt_manip.framework.spec import TreeSpec
from bt_manip.framework.spec_yaml import load, read_tree_file

TREE_ENTRY_POINT_GROUP = "bt_manip.trees"
YAML_SUFFIXES = (".yaml", ".yml")


@dataclass(frozen=True)
class TreeEntry:
    """One named tree.

    Attributes:
        name: the name used with ``--tree``.
        distribution: providing distribution and version, e.g. ``bt-manip 0.1.0``.
        target: the entry-point value, ``package:file.yaml`` or ``module:callable``.
    """

    name: str
    distribution: str
    target: str

    @property
    def is_yaml(self) -> bool:
        """Whether the tree is a YAML resource (else a callable returning a TreeSpec)."""
        return self.target.endswith(YAML_SUFFIXES)

    @property
    def source(self) -> str:
        """Where the tree comes from, for listings: ``package/file.yaml`` or ``module:callable``."""
        if self.is_yaml:
            package, _, resource = self.target.partition(":")
            return f"{package}/{resource}"
        return self.target

    def path(self) -> Path:
        """The YAML file of a YAML tree.

        Raises:
            TreeFileError: the package cannot be imported or has no such file, or the tree is a
                callable.
        """
        if not self.is_yaml:
            raise TreeFileError(f"tree {self.name!r} ({self.target}) is built by a callable")
        package, _, resource = self.target.partition(":")
        try:
            files = importlib.resources.files(package)
        except Exception as exc:  # noqa: BLE001 - a broken plugin's import error, with its dist
            raise self._error(f"{type(exc).__name__}: {exc}") from exc
        candidate = files / resource
        if not candidate.is_file():
            raise self._error(f"package {package!r} has no file {resource!r}")
        with importlib.resources.as_file(candidate) as path:
            return Path(path)

    def load(self) -> TreeSpec:
        """Read (YAML) or build (callable) the tree.

        Raises:
            TreeFileError: the plugin cannot be imported, the callable raised or returned
                something else than a TreeSpec, or the YAML file cannot be read.
        """
        if self.is_yaml:
            return load(self.path())
        module_name, _, attribute = self.target.partition(":")
        try:
            factory = importlib.import_module(module_name)
            for part in attribute.split(".") if attribute else ():
                factory = getattr(factory, part)
            spec = factory()
        except Exception as exc:  # noqa: BLE001 - anything the plugin raises, with its dist
            raise self._error(f"{type(exc).__name__}: {exc}") from exc
        if not isinstance(spec, TreeSpec):
            raise self._error(f"returned {type(spec).__name__} {spec!r:.60}, not a TreeSpec")
        if spec.source is None:
            spec = dataclasses.replace(spec, source=f"<tree {self.name} from {self.target}>")
        return spec

    def _error(self, reason: str) -> TreeFileError:
        return TreeFileError(
            f"tree {self.name!r} from distribution {self.distribution!r} ({self.target}) failed "
            f"to load: {reason}"
        )


class TreeCatalogue:
    """Tree names -> :class:`TreeEntry`; conflicting names are kept and fail on lookup.

    Args:
        entries: the declared trees (several entries of one name make a conflict).
        left_out: name -> why the distributions that declare it are not read.
    """

    def __init__(
        self, entries: Iterable[TreeEntry] = (), left_out: dict[str, list[str]] | None = None
    ) -> None:
        self._entries: dict[str, list[TreeEntry]] = {}
        for entry in entries:
            declared = self._entries.setdefault(entry.name, [])
            if any(
                distribution_name(d.distribution) == distribution_name(entry.distribution)
                and d.target == entry.target
                for d in declared
            ):
                continue  # the same distribution seen twice on sys.path
            declared.append(entry)
        self._left_out = dict(left_out or {})

    @classmethod
    def from_entry_points(
        cls, group: str = TREE_ENTRY_POINT_GROUP, selection: PluginSelection | None = None
    ) -> TreeCatalogue:
        """The trees declared in ``group`` by the distributions ``selection`` reads."""
        selected = select_entry_points(group, selection)
        entries = [TreeEntry(d.name, d.distribution, d.target) for d in selected.declarations]
        return cls(entries, selected.left_out)

    def names(self) -> list[str]:
        """Sorted tree names, conflicting ones included."""
        return sorted(self._entries)

    def entries(self) -> list[TreeEntry]:
        """Every entry, sorted by name and distribution (conflicting ones all listed)."""
        rows = [entry for entries in self._entries.values() for entry in entries]
        return sorted(rows, key=lambda e: (e.name, e.distribution))

    def conflicts(self) -> dict[str, list[TreeEntry]]:
        """Names declared by more than one distribution -> their entries."""
        return {n: list(e) for n, e in sorted(self._entries.items()) if len(e) > 1}

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def entry(self, name: str) -> TreeEntry:
        """The entry of ``name``.

        Raises:
            DuplicatePrimitiveError: two distributions declare ``name`` (``kind`` ``tree``).
            TreeFileError: no such name (the message has a did-you-mean or says why the
                distribution that declares it is not read).
        """
        entries = self._entries.get(name)
        if entries is None:
            raise TreeFileError(f"{name}: no such tree file or named tree ({self._hint(name)})")
        if len(entries) > 1:
            raise DuplicatePrimitiveError(
                name, entries[0].distribution, entries[1].distribution, kind="tree"
            )
        return entries[0]

    def _hint(self, name: str) -> str:
        from bt_manip.framework.registry import did_you_mean

        reasons = self._left_out.get(name)
        if reasons:
            return f"{name!r} is " + "; ".join(reasons)
        return did_you_mean(name, self.names()) or f"named trees: {', '.join(self.names())}"


@lru_cache(maxsize=1)
def default_catalogue() -> TreeCatalogue:
    """The process-wide catalogue of installed trees (built once, on first use)."""
    return TreeCatalogue.from_entry_points()


def load_tree(
    tree: str | os.PathLike[str] | TreeSpec, catalogue: TreeCatalogue | None = None
) -> TreeSpec:
    """The tree ``tree`` stands for: a TreeSpec as is, an existing file, or a catalogue name.

    Args:
        tree: a :class:`TreeSpec`, a tree file, or a name (``level2``, a plugin's tree).
        catalogue: where names are looked up; default :func:`default_catalogue`.

    Raises:
        TreeFileError: no such file or name, an unreadable file, a broken plugin tree.
        DuplicatePrimitiveError: two distributions declare the name.
    """
    if isinstance(tree, TreeSpec):
        return tree
    if Path(tree).is_file():
        return load(tree)
    return (catalogue or default_catalogue()).entry(os.fspath(tree)).load()


def read_tree(
    name_or_file: str | os.PathLike[str], catalogue: TreeCatalogue | None = None
) -> tuple[TreeSpec | None, list[Issue]]:
    """Read a tree file or named tree, with every structural issue of a YAML file (for
    ``validate``; a callable tree has none).

    Raises:
        TreeFileError: as :func:`load_tree`.
        DuplicatePrimitiveError: two distributions declare the name.
    """
    if Path(name_or_file).is_file():
        return read_tree_file(name_or_file)
    entry = (catalogue or default_catalogue()).entry(os.fspath(name_or_file))
    if entry.is_yaml:
        return read_tree_file(entry.path())
    return entry.load(), []
