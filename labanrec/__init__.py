"""labanrec: record, annotate, retime and replay expressive Laban-Shape trajectories.

The Python API mirrors the CLI::

    import labanrec
    expression = labanrec.get_expression("shy")
    result = labanrec.record(labanrec.RecordConfig(expression, Path("shy.mcap")))
    annotation = labanrec.annotate("shy.mcap")          # or annotate((time_s, q_rad))
    print(annotation.labels["time"].value, annotation.passed)

The package is layered, imports pointing one way (``tests/test_layers.py`` checks it)::

    cli      the click commands and the demo
    viz      Rerun views, figures and survey videos (beside it, study: the survey's analysis)
    motion   retime and replay, with their output files
    sim      the MuJoCo scene, teaching session and recorder
    laban    expressions, descriptors, segmentation, thresholds, annotation
    io       the file contract: MCAP, CDR, message definitions, the one Recording read
    robot    the arm: model, limits, frames, transforms, workspace
    errors, version

The names below are attributes loaded on first use (PEP 562), so that ``import labanrec``
does not import MuJoCo, Pinocchio or Rerun until a stage needs them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from labanrec.errors import LabanrecError
from labanrec.version import __version__

if TYPE_CHECKING:
    from labanrec.laban.annotate import Annotation, annotate
    from labanrec.laban.expressions import (
        BUILTIN_EXPRESSIONS,
        Expression,
        get_expression,
        load_expression_file,
    )
    from labanrec.motion.replay import ReplayOptions, replay
    from labanrec.motion.retime import RetimeRequest, retime
    from labanrec.sim.record import RecordConfig, RecordResult, record

# Public name -> the module that defines it.
_LAZY = {
    "Annotation": "labanrec.laban.annotate",
    "annotate": "labanrec.laban.annotate",
    "BUILTIN_EXPRESSIONS": "labanrec.laban.expressions",
    "Expression": "labanrec.laban.expressions",
    "get_expression": "labanrec.laban.expressions",
    "load_expression_file": "labanrec.laban.expressions",
    "RecordConfig": "labanrec.sim.record",
    "RecordResult": "labanrec.sim.record",
    "record": "labanrec.sim.record",
    "ReplayOptions": "labanrec.motion.replay",
    "replay": "labanrec.motion.replay",
    "RetimeRequest": "labanrec.motion.retime",
    "retime": "labanrec.motion.retime",
}


def __getattr__(name: str) -> Any:
    """Load a public name from its module on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'labanrec' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})  # a name once loaded is in both


__all__ = [
    "BUILTIN_EXPRESSIONS",
    "Annotation",
    "Expression",
    "LabanrecError",
    "RecordConfig",
    "RecordResult",
    "ReplayOptions",
    "RetimeRequest",
    "__version__",
    "annotate",
    "get_expression",
    "load_expression_file",
    "record",
    "replay",
    "retime",
]
