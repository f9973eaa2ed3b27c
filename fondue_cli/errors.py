"""User-facing errors: what is wrong, where (file:line:column), and what would be right.

Every stage that reads user input collects *all* its mistakes in a :class:`Diagnostics`
and raises one :class:`FondueError` carrying them, so that a user fixes a task file in one
round instead of one error per run. The CLI prints them and exits non-zero; nothing the
user did wrong ever ends in a traceback.

:class:`FondueError` is the user-facing branch of fondue's exceptions
(:mod:`fondue_cli.exceptions`, root :class:`~fondue_cli.exceptions.FondueException`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from fondue_cli.exceptions import FondueException


@dataclass(frozen=True)
class Mark:
    """A place in a file: 1-based line and column, as editors count them."""

    file: str
    line: int
    column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


@dataclass(frozen=True)
class Diagnostic:
    """One mistake: ``message`` says what is wrong, ``hint`` what would be right."""

    message: str
    mark: Mark | None = None
    hint: str | None = None
    file: str | None = None  # when there is a file but no position in it

    def as_dict(self) -> dict[str, str | int | None]:
        """The diagnostic for machines (``--json``): file, line, column (1-based; None when
        there is no position), message, hint."""
        return {"file": self.mark.file if self.mark else self.file,
                "line": self.mark.line if self.mark else None,
                "column": self.mark.column if self.mark else None,
                "message": self.message, "hint": self.hint}

    def __str__(self) -> str:
        where = str(self.mark) if self.mark else (self.file or "")
        text = f"{where}: error: {self.message}" if where else f"error: {self.message}"
        if self.hint:
            text += f"\n    hint: {self.hint}"
        return text


#: Every exit status of the ``fondue`` command, the one definition: ``fondue --help`` shows
#: it and README.md's "Exit codes" table is :func:`exit_code_table` (tests/test_conventions.py).
EXIT_CODES: dict[int, str] = {
    0: "done: the files were valid, the plan was written, the run tracked the whole plan",
    1: "a problem to fix outside the input files: a tool or a serial port missing, a robot that "
       "cannot be reached, a log found truncated or damaged, an output that cannot be written",
    2: "bad input: a task, recipe or option is wrong (each mistake named with file:line:column), "
       "or an unknown command",
    3: "infeasible: no plan meets every constraint (validate, plan and run share the verdict); "
       "nothing is written, nothing moves",
    4: "the run was stopped (a limit, the tracking bound, NaN, a collision, a robot's reflex, a "
       "failed recipe step); the arms were held still",
    70: "internal error: a bug in fondue (FONDUE_DEBUG=1 shows the traceback)",
    130: "interrupted (Ctrl-C); on robots, the arms are brought to rest first",
}


def exit_code_table() -> str:
    """:data:`EXIT_CODES` as the Markdown table of README.md's "Exit codes"."""
    rows = ["| code | meaning |", "| --- | --- |"]
    rows += [f"| {code} | {meaning} |" for code, meaning in EXIT_CODES.items()]
    return "\n".join(rows)


class FondueError(FondueException):
    """An error the user can act on. ``exit_code`` is what the CLI returns (:data:`EXIT_CODES`):
    2 = bad input (task file, options), 3 = infeasible plan, 4 = run stopped, 1 = anything else
    the user must fix (missing tool, port gone).

    ``diagnostics``: each mistake (:class:`Diagnostic`: message, mark, hint, file).
    """

    def __init__(self, diagnostics: Iterable[Diagnostic] | str, exit_code: int = 2):
        if isinstance(diagnostics, str):
            diagnostics = [Diagnostic(diagnostics)]
        self.diagnostics: list[Diagnostic] = list(diagnostics)
        self.exit_code = exit_code
        super().__init__("\n".join(str(d) for d in self.diagnostics))


@dataclass
class Diagnostics:
    """Collects mistakes while a stage goes on; :meth:`raise_if_any` ends the stage."""

    file: str | None = None
    items: list[Diagnostic] = field(default_factory=list)

    def error(self, message: str, mark: Mark | None = None, hint: str | None = None) -> None:
        self.items.append(Diagnostic(message, mark, hint, None if mark else self.file))

    def extend(self, other: Iterable[Diagnostic]) -> None:
        self.items.extend(other)

    def __bool__(self) -> bool:
        return bool(self.items)

    def __len__(self) -> int:
        return len(self.items)

    def raise_if_any(self, exit_code: int = 2) -> None:
        if self.items:
            items = sorted(
                self.items,
                key=lambda d: (d.mark.line, d.mark.column) if d.mark else (1 << 30, 0),
            )
            raise FondueError(items, exit_code)
