"""Errors of tree files: where (file, line, column), which key, what is wrong and what would be valid."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from afi_bt.params import closest_first

#: How many valid choices a message lists before it abbreviates with "...".
MAX_CHOICES_SHOWN = 8


@dataclass(frozen=True)
class SourcePos:
    """A place in a tree file; line and column are 1-based (0 when the error has no place, e.g. `--set`).

    Attributes:
        file: the file as shown to the user (relative to the working directory when below it).
        line: 1-based line.
        column: 1-based column.
    """

    file: str
    line: int = 0
    column: int = 0

    def __str__(self) -> str:
        if self.line <= 0:
            return self.file
        return f"{self.file}:{self.line}:{self.column}"


@dataclass(frozen=True)
class TreeError:
    """One problem in a tree file.

    Attributes:
        file: the file as shown to the user ("--set" for a command-line override).
        line: 1-based line of the offending node (0: unknown).
        column: 1-based column of the offending node (0: unknown).
        key: the key at fault (a YAML key, a parameter name, an override path), or None.
        message: what is wrong, in a sentence a user can act on.
        choices: what would have been valid, closest match first (may be empty).
    """

    file: str
    line: int
    column: int
    key: str | None
    message: str
    choices: tuple[str, ...] = field(default_factory=tuple)

    @classmethod
    def at(cls, pos: SourcePos, key: str | None, message: str, choices: Iterable[str] = ()) -> TreeError:
        return cls(pos.file, pos.line, pos.column, key, message, tuple(choices))

    @property
    def pos(self) -> SourcePos:
        return SourcePos(self.file, self.line, self.column)

    def __str__(self) -> str:
        text = f"{self.pos}: {self.message}"
        if self.key is not None:
            text += f" (key: {self.key})"
        if self.choices:
            shown = ", ".join(self.choices[:MAX_CHOICES_SHOWN])
            more = ", ..." if len(self.choices) > MAX_CHOICES_SHOWN else ""
            text += f"; did you mean: {shown}{more}"
        return text


def closest(word: str, choices: Iterable[str]) -> list[str]:
    """`choices` with the ones most like `word` first; empty when there are none."""
    choices = list(choices)
    return closest_first(word, choices) if choices else []


class TreeFileError(ValueError):
    """A tree file (or an override of it) is invalid; `errors` holds every problem found, in file order.

    Attributes:
        errors: the problems, each with file, line, column, key, message and choices.
    """

    def __init__(self, errors: Iterable[TreeError]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(str(e) for e in self.errors) or "invalid tree")
