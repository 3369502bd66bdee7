"""labanrec as it was at an earlier commit, beside today's, for the benchmarks' side-by-side
comparisons: one module (``git show COMMIT:PATH``, loaded under a new name), or the whole
package written to a folder (``git archive``) for a process of its own."""

from __future__ import annotations

import importlib.util
import io
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent


def module_at(commit: str, relative_path: str, name: str) -> ModuleType:
    """The file ``relative_path`` (e.g. ``labanrec/motion/time_law.py``) at ``commit``,
    imported as the module ``name``; its own imports are today's."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{relative_path}"],
                          capture_output=True, text=True, check=True).stdout  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"{name}.py"
        path.write_text(text)
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return module


def package_at(commit: str, folder: Path) -> Path:
    """``labanrec/`` as it was at ``commit``, written under ``folder`` (run a process with
    ``PYTHONPATH=folder`` to import it); returns ``folder``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "labanrec"],
                             capture_output=True, check=True).stdout  # fmt: skip
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return folder
