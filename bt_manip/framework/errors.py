"""Errors of the bt_manip framework, each naming the place it is about.

Every error a user can cause (a bad tree file, a broken plugin, a primitive that raises) is one of
these classes and formats as one line that names the place: ``file:line``, the node path in the
tree, or the distribution that provides a plugin. The CLI prints ``str(error)`` and exits non-zero;
it never shows a traceback unless ``--debug`` is given.

Values quoted in messages are excerpts (:func:`excerpt`): a message names the place of a problem
and shows a few dozen characters of what is there, never a whole node or file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import islice

MAX_EXCERPT_CHARS = 60
"""Longest excerpt of a value quoted in an error message [characters]."""
MAX_MESSAGE_CHARS = 400
"""Longest message an :class:`Issue` prints [characters]; longer ones are cut (a safety net:
messages quote values through :func:`excerpt`)."""
MAX_NODE_PATH_CHARS = 200
"""Longest node path a :class:`Place` prints [characters]; longer ones keep their start (the
tree) and their end (the node) around ``...``."""
_EXCERPT_ITEMS = 4
"""Items of a mapping, list or set shown before ``...``."""
_EXCERPT_LEVELS = 2
"""Levels of nested containers shown before ``...``."""
_EXCERPT_INT_BITS = 200
"""Integers with more bits than this (about 60 digits) are shown by their size only."""


def shorten(text: str, max_chars: int = MAX_EXCERPT_CHARS) -> str:
    """``text`` cut to at most ``max_chars`` characters, ending in ``...`` when cut."""
    if len(text) <= max_chars:
        return text
    return text[: max(max_chars - 3, 0)] + "..."


def excerpt(value: object, max_chars: int = MAX_EXCERPT_CHARS) -> str:
    """A short ``repr`` of ``value`` for an error message, at most ``max_chars`` characters.

    The work is bounded too: only the first items of containers, the first levels of nesting
    and the first characters of strings are looked at, so a huge or deeply nested value costs
    no more than a small one.
    """
    return shorten(_bounded_repr(value, _EXCERPT_LEVELS, max_chars), max_chars)


def _bounded_repr(value: object, levels: int, max_chars: int) -> str:
    if isinstance(value, dict):
        if levels <= 0:
            return "{...}" if value else "{}"
        items = [
            f"{_bounded_repr(k, levels - 1, max_chars)}: {_bounded_repr(v, levels - 1, max_chars)}"
            for k, v in islice(value.items(), _EXCERPT_ITEMS)
        ]
        more = ", ..." if len(value) > _EXCERPT_ITEMS else ""
        return "{" + ", ".join(items) + more + "}"
    if isinstance(value, (list, tuple, set, frozenset)):
        opening, closing = "{}"
        if isinstance(value, list):
            opening, closing = "[]"
        elif isinstance(value, tuple):
            opening, closing = "()"
        if levels <= 0:
            return f"{opening}...{closing}" if value else f"{opening}{closing}"
        items = [
            _bounded_repr(item, levels - 1, max_chars) for item in islice(value, _EXCERPT_ITEMS)
        ]
        more = ", ..." if len(value) > _EXCERPT_ITEMS else ""
        if isinstance(value, tuple) and len(value) == 1:
            more = ","
        return opening + ", ".join(items) + more + closing
    if isinstance(value, (str, bytes, bytearray)):
        cut = value[: max_chars + 1]
        text = repr(cut)
        return text if len(cut) == len(value) else text + "..."
    if isinstance(value, int) and value.bit_length() > _EXCERPT_INT_BITS:
        return f"<integer of about {int(value.bit_length() * 0.30103)} digits>"
    return repr(value)


class BtManipError(Exception):
    """Base class of all framework errors (catch this to catch them all)."""


@dataclass(frozen=True)
class Place:
    """Where something is: a file and line (1-based) when known, and a node path in a tree.

    Attributes:
        file: the tree file, or ``None`` for trees built in Python.
        line: 1-based line in ``file``, or ``None`` when unknown.
        node_path: ``/``-separated path of the node, e.g. ``level1/carry/Reposition``.
    """

    file: str | None = None
    line: int | None = None
    node_path: str | None = None

    def __str__(self) -> str:
        location = ""
        if self.file is not None:
            location = self.file if self.line is None else f"{self.file}:{self.line}"
        if self.node_path:
            path = self.node_path
            if len(path) > MAX_NODE_PATH_CHARS:
                keep = (MAX_NODE_PATH_CHARS - 3) // 2
                path = f"{path[:keep]}...{path[-keep:]}"
            location = f"{location} [{path}]" if location else f"[{path}]"
        return location or "<unknown place>"

    def at(self, node_path: str | None = None, line: int | None = None) -> Place:
        """Return a copy with a refined node path and/or line."""
        return Place(
            file=self.file,
            line=self.line if line is None else line,
            node_path=self.node_path if node_path is None else node_path,
        )


@dataclass(frozen=True)
class Issue:
    """One problem found by validation.

    Attributes:
        place: where the problem is.
        message: what is wrong, one line.
        hint: how to fix it, e.g. ``did you mean 'Grasp'?``; empty when none.
        detail: more text for ``--debug`` (a broken plugin's traceback); not part of equality
            or of the one-line form.
    """

    place: Place
    message: str
    hint: str = ""
    detail: str = field(default="", compare=False, repr=False)

    def __str__(self) -> str:
        text = f"{self.place}: {shorten(self.message, MAX_MESSAGE_CHARS)}"
        return f"{text} ({self.hint})" if self.hint else text


class TreeFileError(BtManipError, ValueError):
    """A tree file cannot be read or parsed (missing file, YAML syntax error, wrong format)."""


class ValidationError(BtManipError, ValueError):
    """A tree spec has problems; ``issues`` holds every one of them, not just the first."""

    def __init__(self, issues: list[Issue]) -> None:
        self.issues = list(issues)
        count = len(self.issues)
        head = f"{count} problem{'s' if count != 1 else ''} in tree"
        super().__init__(head + "".join(f"\n  {issue}" for issue in self.issues))


class RegistryError(BtManipError, LookupError):
    """Base class of registry problems."""


class UnknownPrimitiveError(RegistryError):
    """No primitive or condition of that name is registered."""


class DuplicatePrimitiveError(RegistryError):
    """Two distributions (or two explicit registrations) claim the same primitive (or tree) name.

    Attributes:
        name: the shared name.
        first / second: the two distributions, e.g. ``acme-prims 1.2``.
        kind: ``primitive`` or ``tree``.
    """

    def __init__(self, name: str, first: str, second: str, kind: str = "primitive") -> None:
        self.name, self.first, self.second, self.kind = name, first, second, kind
        if first.startswith("<") or second.startswith("<"):  # an explicit registration
            fix = "pass replace=True to register() to replace it"
        else:
            fix = (
                f"choose one with --prefer {name}={first.split(' ')[0]} (or --plugin-deny one of "
                "them), or uninstall one"
            )
        super().__init__(
            f"{kind} name {name!r} is provided by both {first!r} and {second!r}; {fix}"
        )


class PluginLoadError(RegistryError):
    """A plugin's entry point failed to import or does not provide a valid primitive class.

    Attributes:
        name: the entry-point (primitive) name.
        distribution: the distribution that declares it, e.g. ``acme-prims 1.2``.
        target: the entry-point value, e.g. ``acme_prims.grasp:PinchGrasp``.
        reason: what went wrong, e.g. ``ModuleNotFoundError: No module named 'acme_prims'``.
        traceback_text: the formatted traceback of the import error (``""`` when there was none,
            e.g. the entry point gave something that is not a primitive class).
    """

    def __init__(
        self, name: str, distribution: str, target: str, reason: str, traceback_text: str = ""
    ) -> None:
        self.name, self.distribution, self.target, self.reason = name, distribution, target, reason
        self.traceback_text = traceback_text
        super().__init__(
            f"plugin {name!r} from distribution {distribution!r} ({target}) failed to load: "
            f"{reason}"
        )


class NodeExecutionError(BtManipError, RuntimeError):
    """A user hook of a tree node raised; carries the node path and the simulation time.

    Attributes:
        node_path: path of the node whose hook raised.
        hook: ``on_start``, ``on_running`` or ``on_halted``.
        sim_time_s: simulation time of the tick [s], ``None`` without a clock.
        original: the exception raised by the hook (also ``__cause__``).
        traceback_text: the formatted traceback of ``original``.
    """

    def __init__(
        self,
        node_path: str,
        hook: str,
        sim_time_s: float | None,
        original: BaseException,
        traceback_text: str = "",
    ) -> None:
        self.node_path, self.hook, self.sim_time_s = node_path, hook, sim_time_s
        self.original, self.traceback_text = original, traceback_text
        when = "" if sim_time_s is None else f" at t={sim_time_s:.3f} s"
        super().__init__(
            f"[{node_path}] {hook}() raised {type(original).__name__}: {original}{when}"
        )


class GraphvizNotFoundError(BtManipError, RuntimeError):
    """SVG output needs Graphviz's ``dot`` program, which is not on PATH."""
