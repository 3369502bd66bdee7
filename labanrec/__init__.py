"""labanrec: record, annotate, retime and replay expressive Laban-Shape trajectories.

The Python API mirrors the CLI::

    import labanrec
    expression = labanrec.get_expression("shy")
    result = labanrec.record(labanrec.RecordConfig(expression, Path("shy.mcap")))
"""

from __future__ import annotations

__version__ = "0.1.0"

from labanrec.errors import LabanrecError
from labanrec.expressions import (
    BUILTIN_EXPRESSIONS,
    Expression,
    get_expression,
    load_expression_file,
)
from labanrec.record import RecordConfig, RecordResult, record

__all__ = [
    "BUILTIN_EXPRESSIONS",
    "Expression",
    "LabanrecError",
    "RecordConfig",
    "RecordResult",
    "__version__",
    "get_expression",
    "load_expression_file",
    "record",
]
