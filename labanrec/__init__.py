"""labanrec: record, annotate, retime and replay expressive Laban-Shape trajectories.

The Python API mirrors the CLI::

    import labanrec
    expression = labanrec.get_expression("shy")
    result = labanrec.record(labanrec.RecordConfig(expression, Path("shy.mcap")))
    annotation = labanrec.annotate("shy.mcap")          # or annotate((time_s, q_rad))
    print(annotation.labels["time"].value, annotation.passed)
"""

from __future__ import annotations

__version__ = "0.1.0"

from labanrec.annotate import Annotation, annotate
from labanrec.errors import LabanrecError
from labanrec.expressions import (
    BUILTIN_EXPRESSIONS,
    Expression,
    get_expression,
    load_expression_file,
)
from labanrec.record import RecordConfig, RecordResult, record
from labanrec.replay import ReplayOptions, replay
from labanrec.retime import RetimeRequest, retime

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
