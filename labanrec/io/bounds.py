"""Bounds on what labanrec parses from files other people made.

A metadata record of a recording (:func:`labanrec.io.mcapfile.read_metadata`) and an
expression file (:func:`labanrec.laban.expressions.load_expression_file`) are refused
before they are parsed when they are larger than their bound, and after parsing when
they nest deeper than :data:`MAX_DEPTH` or hold more than :data:`MAX_NODES` values
(counted as a reader walks them, so a YAML document of aliases to aliases, small on
disk and huge once walked, is refused after :data:`MAX_NODES` steps). YAML is read with
``yaml.safe_load`` only (no Python objects); JSON and TOML parsers have no depth option,
and their recursion error on deep nesting is turned into the same refusal.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

METADATA_RECORD_MAX_BYTES = 16 * 1024 * 1024
"""The largest metadata record read (labanrec writes a few kB)."""
EXPRESSION_FILE_MAX_BYTES = 1024 * 1024
"""The largest expression file read (the built-in ones would take under 2 kB)."""
MAX_DEPTH = 64
"""The deepest nesting of lists and tables accepted."""
MAX_NODES = 1_000_000
"""The most values (walked, aliases counted each time) accepted in one document."""


def structure_problem(data: object, *, max_depth: int = MAX_DEPTH,
                      max_nodes: int = MAX_NODES) -> str | None:  # fmt: skip
    """What is wrong with the shape of parsed ``data``, or None when it is within bounds.

    The walk stops at the first bound crossed: at most ``max_nodes`` steps.
    """
    stack: list[tuple[object, int]] = [(data, 1)]
    nodes = 1
    while stack:
        value, depth = stack.pop()
        children: Collection[object]
        if isinstance(value, Mapping):
            children = value.values()
        elif isinstance(value, list | tuple):
            children = value
        else:
            continue
        count = len(children)
        if not count:
            continue
        if depth >= max_depth:
            return f"nests deeper than {max_depth} levels"
        nodes += count
        if nodes > max_nodes:
            return f"holds more than {max_nodes} values"
        stack.extend((child, depth + 1) for child in children)
    return None


class DuplicateKey(ValueError):
    """A key given twice in one table of a file (TOML refuses it itself; ``json`` and
    PyYAML keep the last, unsaid)."""


def unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object (``json.loads(..., object_pairs_hook=unique_keys)``), refusing a key
    given twice (:class:`DuplicateKey`)."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise DuplicateKey(f"key {key!r} given twice")
        out[key] = value
    return out
