"""Progress on stderr that suits where stderr goes.

On a terminal, a bar redrawn in place (``record sad [######----]  3.50/14.29 s``). Into a
pipe or a log file, two lines at most: one when the work is under way and one when it
ends, never a frame per update. For ``labanrec record`` the first line,
``record NAME: started, D s to simulate``, is written once the take's first block is in
the file: a script (or a test) that waits for it knows the take is under way.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import TextIO, TypeVar

import click

BAR_WIDTH = 30


class Progress:
    """A progress callback, ``progress(done, total)``, in seconds of the work.

    Args:
        label: What is under way (``record sad``).
        stream: Where to write (default: ``sys.stderr`` as it is when made).
        work: What the seconds are, for the line off a terminal ("to simulate").
    """

    def __init__(self, label: str, stream: TextIO | None = None, work: str = "to simulate") -> None:
        self.label = label
        self.work = work
        self.stream = sys.stderr if stream is None else stream
        self.on_terminal = _is_terminal(self.stream)
        self.started = False
        self.done_s = 0.0
        self.total_s = 0.0
        self._line_open = False  # a bar frame without its newline yet
        self._stopped = False

    def stop(self) -> None:
        """The work ended early without raising (a replay's safety stop, an interrupt that
        brought the arm to rest): the end line says stopped, not done."""
        self._stopped = True

    def __call__(self, done: float, total: float) -> None:
        self.done_s, self.total_s = done, total
        if self.on_terminal:
            fraction = 0.0 if total <= 0 else min(done / total, 1.0)
            filled = int(round(fraction * BAR_WIDTH))
            bar = "#" * filled + "-" * (BAR_WIDTH - filled)
            self._write(f"\r{self.label} [{bar}] {done:6.2f}/{total:.2f} s", nl=fraction >= 1.0)
            self._line_open = fraction < 1.0
        elif not self.started:
            # Started before the line is written: an interrupt that arrives while it is
            # being written still gets its end line.
            self.started = True
            self._write(f"{self.label}: started, {total:.2f} s {self.work}")
        self.started = True

    def close(self, finished: bool) -> None:
        """End the output: the bar's line on a terminal, else the one end line."""
        if self.on_terminal:
            if self._line_open:
                self._write("")
                self._line_open = False
        elif self.started:
            if finished and not self._stopped:
                self._write(f"{self.label}: done, {self.done_s:.2f} of {self.total_s:.2f} s")
            else:
                self._write(f"{self.label}: stopped at {self.done_s:.2f} of {self.total_s:.2f} s")

    def _write(self, text: str, nl: bool = True) -> None:
        _echo(self.stream, text, nl=nl)


class Steps:
    """The named steps of a longer command (``recording happy ...``), ``steps(text)``.

    On a terminal each step is a line; into a pipe or a log file only the first step's
    line and one end line.
    """

    def __init__(self, label: str, stream: TextIO | None = None) -> None:
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.on_terminal = _is_terminal(self.stream)
        self.started = False
        self.count = 0

    def __call__(self, text: str) -> None:
        self.count += 1
        if self.on_terminal:
            _echo(self.stream, text)
        elif not self.started:
            self.started = True  # before the line, as in Progress
            _echo(self.stream, f"{self.label}: started, {text}")
        self.started = True

    def close(self, finished: bool) -> None:
        """The end line, off a terminal."""
        if not self.on_terminal and self.started:
            state = "done" if finished else "stopped"
            _echo(self.stream, f"{self.label}: {state} after {self.count} steps")


_Printer = TypeVar("_Printer", Progress, Steps)


@contextlib.contextmanager
def _closed(printer: _Printer) -> Iterator[_Printer]:
    """``printer`` for a ``with`` block, closed as finished when the block ends normally,
    as stopped when it raises."""
    try:
        yield printer
    except BaseException:
        printer.close(finished=False)
        raise
    printer.close(finished=True)


@contextlib.contextmanager
def progress(
    label: str, enabled: bool = True, stream: TextIO | None = None, work: str = "to simulate"
) -> Iterator[Progress | None]:
    """A :class:`Progress` for the ``with`` block (None when not ``enabled``), closed
    as finished when the block ends normally, as stopped when it raises."""
    if not enabled:
        yield None
        return
    with _closed(Progress(label, stream, work)) as printer:
        yield printer


def on_terminal(stream: TextIO | None = None) -> bool:
    """Whether ``stream`` (default: ``sys.stderr``) is a terminal: progress that only a
    person watching needs (a retiming's) is shown there alone."""
    return _is_terminal(sys.stderr if stream is None else stream)


@contextlib.contextmanager
def steps(label: str, enabled: bool = True, stream: TextIO | None = None) -> Iterator[Steps | None]:
    """:class:`Steps` for the ``with`` block (None when not ``enabled``), closed as
    :func:`progress` closes its bar."""
    if not enabled:
        yield None
        return
    with _closed(Steps(label, stream)) as printer:
        yield printer


def _echo(stream: TextIO, text: str, nl: bool = True) -> None:
    click.echo(text, file=stream, nl=nl)
    stream.flush()


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False
