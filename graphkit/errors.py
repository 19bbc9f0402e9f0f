"""The graphkit exception hierarchy and the located problems that graph checking reports.

Every error graphkit raises derives from :class:`GraphkitError`, so a caller can catch the
whole family (as networkx does with ``NetworkXError``). Graph checking does not stop at the
first mistake: it collects :class:`Problem` records, each with a place in a file, and raises
one :class:`GraphCheckError` that lists them all with a count.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass


class GraphkitError(Exception):
    """Root of every exception graphkit raises on purpose."""


class UsageError(GraphkitError):
    """A bad command-line argument or API call (the CLI exits with code 2)."""


class InputError(GraphkitError):
    """Input from outside the graph that cannot be used: a data file that is not what it
    claims to be, a recording with no frames. A run stopped by one exits with code 2, as
    for a bad argument; the message names the file."""


class RegistryError(GraphkitError):
    """A cell name that is not registered, or an entry point that does not load."""


class CellDefinitionError(GraphkitError):
    """A cell class whose declarations are inconsistent (raised when the class is defined)."""


@dataclass(frozen=True)
class Location:
    """A place in a source: a file (or ``<command line>``), 1-based line and column."""

    source: str
    line: int | None = None
    column: int | None = None

    def __str__(self) -> str:
        if self.line is None:
            return self.source
        if self.column is None:
            return f"{self.source}:{self.line}"
        return f"{self.source}:{self.line}:{self.column}"


@dataclass(frozen=True)
class Problem:
    """One thing wrong (``severity='error'``) or suspicious (``'warning'``) in a graph.

    ``kind`` is a stable short identifier (``unknown-cell``, ``type-mismatch``, ``cycle`` …)
    that tests and tools can match on; ``message`` says what is wrong and how to fix it.
    """

    kind: str
    message: str
    location: Location
    severity: str = "error"

    def __str__(self) -> str:
        tag = "" if self.severity == "error" else f"{self.severity}: "
        return f"{self.location}: {tag}{self.message}"


class GraphCheckError(GraphkitError):
    """A graph failed its checks; ``problems`` holds every error and warning found."""

    def __init__(self, problems: Iterable[Problem]):
        self.problems = list(problems)
        errors = [p for p in self.problems if p.severity == "error"]
        lines = [str(p) for p in self.problems]
        count = len(errors)
        head = f"{count} problem{'s' if count != 1 else ''} found"
        super().__init__(head + ":\n" + "\n".join("  " + line for line in lines))

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]


class CellFailure(GraphkitError):
    """A cell raised while the graph ran; names the cell, its class and the frame index.

    The original exception is chained as ``__cause__`` and its traceback is kept.
    """

    def __init__(self, cell_id: str, cell_type: str, frame: int, phase: str,
                 inputs_summary: str, cause: BaseException):
        self.cell_id = cell_id
        self.cell_type = cell_type
        self.frame = frame
        self.phase = phase
        self.inputs_summary = inputs_summary
        self.cause = cause
        where = f"frame {frame}" if phase == "process" else phase
        msg = (f"cell '{cell_id}' ({cell_type}) failed in {where}: "
               f"{type(cause).__name__}: {cause}")
        if inputs_summary:
            msg += f"\n  inputs: {inputs_summary}"
        super().__init__(msg)


def did_you_mean(name: str, choices: Iterable[str], limit: int = 3) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest choices, or ``""`` when none is close."""
    close = difflib.get_close_matches(name, list(choices), n=limit, cutoff=0.6)
    if not close:
        lowered = {c.lower(): c for c in choices}
        if name.lower() in lowered:
            close = [lowered[name.lower()]]
    if not close:
        return ""
    return "; did you mean " + " or ".join(f"'{c}'" for c in close) + "?"


def did_you_mean_cell(name: str, ids: Iterable[str], limit: int = 3) -> str:
    """Like ``did_you_mean`` for cell ids of a graph with sub-graphs: ``kinect`` suggests
    ``tabletop/kinect`` (ids that end in ``/kinect`` come first), and a near miss of the
    last segment (``kinnect``) suggests the full id too."""
    ids = list(ids)
    ending = [i for i in ids if i.endswith("/" + name)]
    if ending:
        return "; did you mean " + " or ".join(f"'{i}'" for i in ending[:limit]) + "?"
    hint = did_you_mean(name, ids, limit)
    if hint:
        return hint
    by_last: dict[str, list[str]] = {}
    for i in ids:
        by_last.setdefault(i.rsplit("/", 1)[-1], []).append(i)
    close = difflib.get_close_matches(name.rsplit("/", 1)[-1], list(by_last), n=limit,
                                      cutoff=0.6)
    full = [i for c in close for i in by_last[c]][:limit]
    return "; did you mean " + " or ".join(f"'{i}'" for i in full) + "?" if full else ""
