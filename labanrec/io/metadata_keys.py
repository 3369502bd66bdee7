"""The keys of labanrec's metadata records, checked against schemas/json/ as a file is read.

A record whose keys are not its schema's (one required missing, or one it does not know)
is a damaged file: a flipped bit in a key makes ``expression`` read ``uxpression``, and
a stage that looked the key up would find nothing there and check nothing. Every stage
reads a file through :func:`labanrec.io.recording.read_recording`, which calls
:func:`check_metadata_keys`, so such a file is refused with one line naming the record
and the key. Only the keys are checked (the schemas' ``required``, ``properties`` and
``additionalProperties: false``, through ``$ref`` and array items); the values are the
stages' to judge, and ``labanrec doctor`` validates whole records with jsonschema
(whose import alone would cost every command 0.1 s).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from labanrec.errors import RecordingFormatError
from labanrec.io.ros2msg import SCHEMA_DIR

METADATA_SCHEMAS: Mapping[str, str] = {
    "labanrec.session": "labanrec.session.schema.json",
    "labanrec.annotation": "labanrec.annotation.schema.json",
    "labanrec.retime": "labanrec.retime.schema.json",
    "labanrec.replay": "labanrec.replay.schema.json",
    "labanrec.import": "labanrec.import.schema.json",
}
"""labanrec's metadata records and their schema files (schemas/json/)."""


@functools.cache
def metadata_schema(schema_file: str) -> dict[str, Any]:
    """A schema of schemas/json/, read once a process (never to be modified)."""
    loaded: dict[str, Any] = json.loads((SCHEMA_DIR / "json" / schema_file).read_text())
    return loaded


def _resolve(node: Mapping[str, Any], root: Mapping[str, Any]) -> Mapping[str, Any]:
    """A schema node with its local ``$ref`` (``#/$defs/name``) followed."""
    seen = 0
    while "$ref" in node and str(node["$ref"]).startswith("#/") and seen < 16:
        target: Any = root
        for part in str(node["$ref"])[2:].split("/"):
            target = target.get(part, {}) if isinstance(target, Mapping) else {}
        node = target if isinstance(target, Mapping) else {}
        seen += 1
    return node


def key_problem(value: Any, node: Mapping[str, Any], root: Mapping[str, Any],
                where: str = "") -> str | None:  # fmt: skip
    """The first key of ``value`` its schema ``node`` does not allow, or that it requires
    and is missing, as one line ("" path for the record itself), else None."""
    node = _resolve(node, root)
    if isinstance(value, Mapping):
        properties = node.get("properties", {})
        for key in node.get("required", ()):
            if key not in value:
                return f"{where + ': ' if where else ''}the key {key!r} is missing"
        for key, item in value.items():
            if key in properties:
                problem = key_problem(item, properties[key], root, f"{where}/{key}".lstrip("/"))
                if problem:
                    return problem
            elif node.get("additionalProperties") is False:
                return f"{where + ': ' if where else ''}an unknown key {key!r}"
    elif isinstance(value, list) and isinstance(node.get("items"), Mapping):
        for i, item in enumerate(value):
            problem = key_problem(item, node["items"], root, f"{where}/{i}".lstrip("/"))
            if problem:
                return problem
    return None


def check_metadata_keys(metadata: Mapping[str, Mapping[str, object]], path: Path) -> None:
    """Refuse a file whose labanrec metadata records' keys are not their schemas'.

    Raises:
        RecordingFormatError: naming the record and the key.
    """
    for name, schema_file in METADATA_SCHEMAS.items():
        record = metadata.get(name)
        if record is None:
            continue
        schema = metadata_schema(schema_file)
        problem = key_problem(record, schema, schema)
        if problem:
            raise RecordingFormatError(
                f"the {name} metadata is damaged: {problem} (its layout: "
                f"schemas/json/{schema_file}; labanrec doctor {path})",
                path=path,
            )
