"""``labanrec`` as a real process, for the tests that are about the process itself
(signals, the exit status, the entry point): its stderr is read with a deadline, so a
test waits for what the command says (a readiness line, a progress frame), never for a
fixed time.
"""

from __future__ import annotations

import contextlib
import os
import pty
import re
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

LONG_TAKE = Path(__file__).resolve().parent / "data" / "long-take.toml"
"""An expression whose take lasts 46.8 s simulated: interrupted a second in, most of it
is still ahead."""

LONG_TAKE_S = 46.8


class Command:
    """``python -m labanrec ARGS`` started now, stdout discarded.

    Args:
        args: The command line after ``labanrec``.
        cwd: Its working folder.
        terminal: Give it a pseudo-terminal as stderr (so it draws its progress bar, as
            in a shell), instead of a pipe.
    """

    def __init__(self, *args: str, cwd: Path | None = None, terminal: bool = False) -> None:
        if terminal:
            self._fd, child_err = pty.openpty()
        else:
            self._fd, child_err = os.pipe()
        try:
            self.proc = subprocess.Popen(  # its own process group: kill() ends its children
                [sys.executable, "-m", "labanrec", *args], start_new_session=True,
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=child_err, cwd=cwd,
            )  # fmt: skip
        finally:
            os.close(child_err)  # the child holds it; reading ends when the child exits
        self.stderr = ""
        self._open = True

    def _read(self, timeout_s: float) -> bool:
        """Read what stderr has within ``timeout_s``; False at its end."""
        if not self._open:
            return False
        with selectors.DefaultSelector() as selector:
            selector.register(self._fd, selectors.EVENT_READ)
            if not selector.select(max(timeout_s, 0.0)):
                return True
        try:
            chunk = os.read(self._fd, 65536)
        except OSError:  # a pseudo-terminal whose child has exited
            chunk = b""
        if not chunk:
            os.close(self._fd)
            self._open = False
            return False
        self.stderr += chunk.decode(errors="replace")
        return True

    def wait_for(self, pattern: str, timeout_s: float = 120.0) -> re.Match[str]:
        """The first match of ``pattern`` in stderr, read as it comes, within ``timeout_s``."""
        return self.wait_until(lambda text: re.search(pattern, text), pattern, timeout_s)

    def wait_until(
        self, found: Callable[[str], T | None], what: str, timeout_s: float = 120.0
    ) -> T:
        """``found(stderr)`` once it is not None, stderr read as it comes, within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            answer = found(self.stderr)
            if answer is not None:
                return answer
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {what} in {timeout_s} s: {self.stderr[-300:]!r}")
            if not self._read(left):
                code = self.proc.wait(timeout_s)
                raise AssertionError(f"exit {code} before {what}: {self.stderr[-300:]!r}")

    def finish(self, timeout_s: float = 60.0) -> int:
        """Wait for the exit (reading the rest of stderr); its exit status."""
        deadline = time.monotonic() + timeout_s
        try:
            while self._read(deadline - time.monotonic()):
                if time.monotonic() > deadline:
                    raise AssertionError(f"still running after {timeout_s} s: {self.stderr!r}")
            return self.proc.wait(max(deadline - time.monotonic(), 1.0))
        finally:
            self.kill()

    def kill(self) -> None:
        """Make sure the process and whatever it started (``view --web``'s Rerun server)
        are gone: a failed test leaves nothing running."""
        with contextlib.suppress(ProcessLookupError):  # an empty group: all of it exited
            os.killpg(self.proc.pid, signal.SIGKILL)
        if self.proc.poll() is None:
            self.proc.wait(30)
        if self._open:
            os.close(self._fd)
            self._open = False
