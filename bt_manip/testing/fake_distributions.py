"""Fake installed distributions for tests: a ``*.dist-info`` with ``entry_points.txt`` on a
``sys.path`` folder is all :mod:`importlib.metadata` needs to see a plugin."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from pathlib import Path


def make_distribution(
    root: Path,
    name: str,
    version: str,
    groups: Mapping[str, Mapping[str, str]],
    modules: Mapping[str, str] | None = None,
) -> Path:
    """Write distribution ``name`` ``version`` under ``root`` (which the caller puts on
    ``sys.path``): ``groups`` maps entry-point group -> {entry name: value}; ``modules`` maps
    module name -> source (``a.b`` is written as ``a/b.py``; packages need their
    ``__init__``). Returns the ``*.dist-info`` folder."""
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    text = ""
    for group, entries in groups.items():
        text += f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in entries.items())
    (info / "entry_points.txt").write_text(text)
    for module, source in (modules or {}).items():
        path = root / (module.replace(".", "/") + ".py")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(source))
    return info
