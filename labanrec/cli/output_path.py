"""The ``-o`` path type of the commands: a trailing slash names a folder, never a file.

``click.Path`` hands a command ``Path("out/")``, which is ``Path("out")``: ``-o out/`` had
written a file named ``out``. :class:`OutputPath` reads the argument as typed first.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import click


class OutputPath(click.Path):
    """``-o``: a file to write (``folder_ok``: or a folder that exists, as import takes).

    An argument ending in a path separator is a folder: refused for a file output, and
    for ``folder_ok`` one that does not exist yet.
    """

    def __init__(self, *, folder_ok: bool = False) -> None:
        super().__init__(dir_okay=folder_ok, path_type=Path)
        self.folder_ok = folder_ok

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        text = os.fspath(value) if isinstance(value, (str, os.PathLike)) else value
        if isinstance(text, str) and text.endswith(("/", os.sep)):
            folder = Path(text)
            if not self.folder_ok:
                self.fail(f"{text} names a folder (it ends in {text[-1]}): give the file to "
                          "write", param, ctx)  # fmt: skip
            if not folder.is_dir():
                self.fail(f"{text}: no such folder (create it, or name the file to write)",
                          param, ctx)  # fmt: skip
        return super().convert(value, param, ctx)
