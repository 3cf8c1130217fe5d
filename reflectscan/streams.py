"""The command line's stdout and stderr, made safe to lose: a broken pipe never stops the work.

``reflectscan estimate DIR 2>&1 | head -1`` closed the pipe after the first progress line: the next one
raised ``BrokenPipeError`` in the middle of the estimation, which ended with exit 1 and no results.  Output
that cannot be written (a reader gone, a full disk under ``> log``, ``/dev/full``) is now dropped, the
command finishes its work, and :func:`lost_output` tells :func:`reflectscan.cli.main` which stream failed
and why, to end with one line and exit 2.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import sys
from collections.abc import Sequence
from typing import Any, TextIO


class GuardedStream:
    """A text stream whose ``write`` and ``flush`` never raise ``OSError``: after the first failure
    (kept in ``failed``) everything written is dropped.  ``stream`` may be None (a stream Python found
    closed at start: output to it is dropped without a word, as it was).

    With ``lines`` (stdout), a write that does not end a line, the text of a ``print`` (its line end comes as
    a write of its own), has its control characters escaped (:func:`reflectscan.options.shown`): a session
    folder named across two lines printed ``wrote /data/a`` and a second line ``b/results`` that a script read
    as another output.  A write that ends a line (argparse's help) is a block of lines and passes as it is."""

    def __init__(self, stream: TextIO | None, name: str, *, lines: bool = False):
        self.stream = stream
        self.name = name
        self.failed: OSError | None = None
        self.lines = lines

    def write(self, text: str) -> int:
        if self.lines and not text.endswith("\n"):
            from reflectscan.options import shown
            text = shown(text)
        if self.stream is not None and self.failed is None:
            try:
                self.stream.write(text)
            except OSError as e:
                self._fail(e)
        return len(text)

    def flush(self) -> None:
        if self.stream is not None and self.failed is None:
            try:
                self.stream.flush()
            except OSError as e:
                self._fail(e)

    def isatty(self) -> bool:
        return self.stream is not None and self.failed is None and self.stream.isatty()

    def _fail(self, e: OSError) -> None:
        """Drop what is still buffered and send later writes of anyone to ``/dev/null`` (the interpreter
        flushes the real stream at exit: "Exception ignored ... BrokenPipeError" and exit 120)."""
        self.failed = e
        with contextlib.suppress(OSError, ValueError, AttributeError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self.stream.fileno())   # type: ignore[union-attr]
            os.close(devnull)

    def __getattr__(self, name: str) -> Any:      # encoding, errors, fileno, buffer ...
        if self.stream is None:
            raise AttributeError(name)
        return getattr(self.stream, name)


def open_standard_descriptors() -> None:
    """Give each of descriptors 0, 1, 2 that is closed (``reflectscan info DIR >&-``) ``/dev/null``:
    else the first file opened takes its number, and anything written to "stdout" (a native
    library's message, a child process) goes into a session's file."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            with contextlib.suppress(OSError):
                new = os.open(os.devnull, os.O_RDWR)
                if new != fd:
                    os.dup2(new, fd)
                    os.close(new)


def guard() -> tuple[TextIO, TextIO]:
    """Put :class:`GuardedStream` in place of ``sys.stdout`` and ``sys.stderr``; returns the two replaced."""
    before = (sys.stdout, sys.stderr)
    if not isinstance(sys.stdout, GuardedStream):
        sys.stdout = GuardedStream(sys.stdout, "stdout", lines=True)   # type: ignore[assignment]
    if not isinstance(sys.stderr, GuardedStream):
        sys.stderr = GuardedStream(sys.stderr, "stderr")   # type: ignore[assignment]
    return before


def restore(before: tuple[TextIO, TextIO]) -> None:
    """Flush the guarded streams and put back the ones :func:`guard` replaced."""
    for s in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            s.flush()
    sys.stdout, sys.stderr = before


def one_line(text: str, names: Sequence[str] = ()) -> str:
    """``text`` on one line: runs of ASCII white space as one space, every other control or separator escaped
    (``str.split`` took a no-break space or U+2028 in a file's name for a space, and misnamed the file).

    ``names`` (the command's arguments, the file an error names) are escaped whole first: a folder named
    across two lines (``a\\nb``) was written ``a b``, a folder that is not there."""
    from reflectscan.options import shown
    for name in sorted({n for n in names if re.search(r"[\t\n\r\f\v]", n)}, key=len, reverse=True):
        text = text.replace(name, shown(name))
    return shown(re.sub(r"[ \t\n\r\f\v]+", " ", text).strip()) or "unknown error"


def named(argv: Sequence[str], error: BaseException) -> list[str]:
    """The names an error line may hold as they were given: each argument, as a path made absolute and
    normalised, and the file an error names (``path``, ``filename``)."""
    names = [str(x) for x in (getattr(error, "path", None), getattr(error, "filename", None),
                              getattr(error, "filename2", None)) if x is not None]
    for a in argv:
        names += [a, os.path.normpath(a), os.path.abspath(a)] if a else []
    return names


class EscapedLines(logging.Handler):
    """Warnings of core and hardware on stderr, one line each with control characters escaped.

    Without a handler Python printed them raw (``logging.lastResort``): a light mover's garbled startup
    line (``hardware.grbl_link``) put the device's control bytes on the terminal, a bell and an escape
    sequence among them."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = one_line(record.getMessage())
        except Exception:           # a record whose arguments do not fit its format
            text = one_line(str(record.msg))
        sys.stderr.write(text + "\n")
        sys.stderr.flush()


def lost_output() -> str | None:
    """``'stdout: Broken pipe'`` when output to a guarded stream failed (stdout first), else None."""
    for s in (sys.stdout, sys.stderr):
        s.flush()
        failed = getattr(s, "failed", None)
        if failed is not None:
            return f"{s.name}: {failed.strerror or failed}"
    return None
