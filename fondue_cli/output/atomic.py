"""Output files appear whole or not at all.

Every file fondue writes for the user — plan file, figure, report, NumPy arrays, a repaired
log, a Rerun recording — is written under a temporary name next to it and renamed to its
name only when the command has succeeded (``os.replace``: atomic on one file system). A
command that fails, at any point, leaves no output file behind and never replaces a good one
with a partial one.

* :func:`atomic_path`: one file; yields the temporary path to write.
* :func:`staged`: several files of one command; all are renamed together at the end, none
  if anything failed (``fondue plan -o plan.json --plot plan.png`` writes both or neither).
* :func:`write_text`: the common case of a text file (a JSON report).

A folder that is missing or cannot be written is a :class:`~fondue_cli.errors.FondueError`
naming the output (exit 1), not an internal error.

The temporary name keeps the file's extension (``.plan.json.3f2a.tmp.json``), because
writers such as matplotlib's ``savefig`` and NumPy's ``savez`` choose the format from it.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from fondue_cli.errors import Diagnostic, FondueError


def temporary_name(path: str | os.PathLike) -> Path:
    """A fresh temporary path in the directory of ``path``, with its extension."""
    p = Path(path)
    return p.with_name(f".{p.name}.{os.getpid()}-{secrets.token_hex(3)}.tmp{p.suffix}")


def _remove(tmp: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()


class Staged:
    """The temporary paths of one command's outputs, renamed by :meth:`commit`."""

    def __init__(self) -> None:
        self._files: list[tuple[Path, Path]] = []  # (temporary, final)

    def path(self, final: str | os.PathLike) -> Path:
        """Where to write ``final`` for now."""
        tmp = temporary_name(final)
        self._files.append((tmp, Path(final)))
        return tmp

    def commit(self) -> None:
        """Rename every written temporary file to its name (a path never written is skipped)."""
        for tmp, final in self._files:
            if tmp.exists():
                os.replace(tmp, final)
        self._files.clear()

    def discard(self) -> None:
        for tmp, _ in self._files:
            _remove(tmp)
        self._files.clear()

    def final(self, name: str | os.PathLike | None) -> Path | None:
        """The output whose temporary path is ``name`` (None if it is none of them)."""
        for tmp, final in self._files:
            if name is not None and Path(name) == tmp:
                return final
        return None


@contextlib.contextmanager
def staged() -> Iterator[Staged]:
    """Outputs of one command: renamed together when the block ends normally, removed if it
    raises (anything, KeyboardInterrupt included)."""
    s = Staged()
    try:
        yield s
    except OSError as err:  # the output's folder is missing, full or not writable
        final = s.final(getattr(err, "filename", None))
        s.discard()
        if final is None:
            raise
        raise FondueError([Diagnostic(f"cannot write {final}: {err.strerror or err}", None,
                                      "check that its folder exists and can be written")],
                          exit_code=1) from None
    except BaseException:
        s.discard()
        raise
    try:
        s.commit()
    except OSError as err:
        s.discard()
        raise FondueError([Diagnostic(f"cannot write {err.filename or 'an output file'}: "
                                      f"{err.strerror or err}", None, None)], exit_code=1) from None


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path for ``path``; it becomes ``path`` if the block succeeds."""
    with staged() as s:
        yield s.path(path)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
