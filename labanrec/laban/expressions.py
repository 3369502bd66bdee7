"""Expressions as data: the paper's six, and user expressions loaded from files.

The six built-in expressions carry the Effort and Shape settings of the paper's table
exactly (laban-spec.md, "The six expressions"). Their waypoints are points on the lines
A, B and C (:mod:`labanrec.robot.workspace`), given by the line parameter ``u`` in [0, 1],
chosen so that each Shape Form is comfortable for the arm:

============================  =====  =====  =====  ===================================
expression                    A      B      C      why
============================  =====  =====  =====  ===================================
happy (Wall-like)             0.76   0.78   0.76   highest: the arm stretches upwards
sad (Ball-like)               0.06   0.06   0.06   low and near: the arm curls in
angry (Pin-like)              0.64   0.66   0.64   far out and forward
shy, both hesitant (Screw)    0.36   0.40   0.36   leaning forward, tool facing down
============================  =====  =====  =====  ===================================

The numbers the paper leaves open (paces, rests, retreat sizes) are in
:data:`labanrec.sim.teaching.TEACHING_TABLE`, beside this table in the README.

A user expression is a TOML, YAML or JSON file::

    name = "proud"
    description = "Upright and open"
    [effort]
    time = "sudden"        # sustained | sudden
    space = "indirect"     # direct | indirect
    flow = "free"          # bound | free
    weight = "strong"      # strong | light
    [shape]
    form = "wall-like"     # wall-like | ball-like | pin-like | screw-like
    quality = "retreating" # optional
    directional = "arc-like"  # spoke-like | arc-like, with quality = "retreating"
    [waypoints]            # line parameter u in [0, 1] on lines A, B, C
    A = 0.9
    B = 0.95
    C = 0.9
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from labanrec.errors import ExpressionError, UnknownExpressionError
from labanrec.io.bounds import (
    EXPRESSION_FILE_MAX_BYTES,
    MAX_DEPTH,
    DuplicateKey,
    structure_problem,
    unique_keys,
)
from labanrec.laban.vocabulary import (
    Directional,
    Flow,
    ShapeForm,
    ShapeQuality,
    Space,
    Term,
    Time,
    Weight,
)
from labanrec.robot.workspace import LINE_ORDER, LINES

_NAME_RE = re.compile(r"^[a-z][a-z0-9_-]{0,63}$")


@dataclass(frozen=True)
class Effort:
    """The four Laban Effort factors of an expression."""

    time: Time
    space: Space
    flow: Flow
    weight: Weight

    def as_dict(self) -> dict[str, str]:
        return {
            "time": self.time.value,
            "space": self.space.value,
            "flow": self.flow.value,
            "weight": self.weight.value,
        }


@dataclass(frozen=True)
class Shape:
    """Laban Shape settings: the Form held, and the optional Quality and Directional mode."""

    form: ShapeForm
    quality: ShapeQuality | None = None
    directional: Directional | None = None

    def __post_init__(self) -> None:
        if self.directional is not None and self.quality is None:
            raise ExpressionError(
                "a Directional mode needs a Shape Quality (retreating)", field="shape.directional"
            )
        if self.quality is not None and self.directional is None:
            raise ExpressionError(
                "the Retreating quality needs a directional mode: "
                f"one of {', '.join(Directional.choices())}",
                field="shape.directional",
            )

    def as_dict(self) -> dict[str, str | None]:
        return {
            "form": self.form.value,
            "quality": None if self.quality is None else self.quality.value,
            "directional": None if self.directional is None else self.directional.value,
        }


@dataclass(frozen=True)
class Expression:
    """An expression: Effort and Shape settings and the waypoints on lines A, B, C.

    Attributes:
        name: Lower-case identifier (``spoke-like-hesitant``).
        title: Display name (``Spoke-Like Hesitant``).
        effort: The Effort settings.
        shape: The Shape settings.
        line_params: Line parameter ``u`` in [0, 1] of the waypoint on A, B and C.
        description: What the expression conveys (from the paper's table).
    """

    name: str
    title: str
    effort: Effort
    shape: Shape
    line_params: tuple[float, float, float]
    description: str = ""

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            raise ExpressionError(
                f"must be lower-case letters, digits, '-' or '_' (got {self.name!r})", field="name"
            )
        if len(self.line_params) != 3:
            raise ExpressionError("needs exactly one point on each of A, B, C", field="waypoints")
        for line, u in zip("ABC", self.line_params, strict=True):
            if not (isinstance(u, int | float) and np.isfinite(u) and 0.0 <= u <= 1.0):
                raise ExpressionError(
                    f"must be a number in [0, 1] (got {u!r})", field=f"waypoints.{line}"
                )

    @property
    def waypoints_m(self) -> np.ndarray:
        """The waypoints in teaching order A, B, C, A: (4, 3), metres, base frame."""
        by_line = dict(zip("ABC", self.line_params, strict=True))
        points = np.array([LINES[name].point(by_line[name]) for name in LINE_ORDER])
        points.setflags(write=False)
        return points

    @property
    def is_hesitant(self) -> bool:
        return self.shape.quality is ShapeQuality.RETREATING

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready description (used in the session metadata)."""
        return {
            "name": self.name,
            "title": self.title,
            "description": self.description,
            "effort": self.effort.as_dict(),
            "shape": self.shape.as_dict(),
            "waypoints": {
                "order": list(LINE_ORDER),
                "line_params": dict(zip("ABC", self.line_params, strict=True)),
                "positions_m": self.waypoints_m.tolist(),
            },
        }


def _builtin(
    name: str,
    title: str,
    effort: tuple[Time, Flow, Space],
    form: ShapeForm,
    params: tuple[float, float, float],
    description: str,
    directional: Directional | None = None,
) -> Expression:
    time, flow, space = effort
    quality = ShapeQuality.RETREATING if directional is not None else None
    return Expression(
        name=name,
        title=title,
        effort=Effort(time=time, space=space, flow=flow, weight=Weight.STRONG),
        shape=Shape(form=form, quality=quality, directional=directional),
        line_params=params,
        description=description,
    )


S, U = Time.SUSTAINED, Time.SUDDEN
BUILTIN_EXPRESSIONS: dict[str, Expression] = {
    e.name: e
    for e in (
        _builtin(
            "happy", "Happy", (U, Flow.FREE, Space.INDIRECT), ShapeForm.WALL, (0.76, 0.78, 0.76),
            "Wall-like: arm stretched upwards, end effector at 45 degrees (stability, strength)",
        ),
        _builtin(
            "sad", "Sad", (S, Flow.BOUND, Space.DIRECT), ShapeForm.BALL, (0.06, 0.06, 0.06),
            "Ball-like: each joint curves inwards from the base (vulnerability, withdrawal)",
        ),
        _builtin(
            "angry", "Angry", (U, Flow.BOUND, Space.DIRECT), ShapeForm.PIN, (0.64, 0.66, 0.64),
            "Pin-like: arm stretched forward to the edge of its reach, end effector at 45 "
            "degrees (tension, aggression)",
        ),
        _builtin(
            "shy", "Shy", (S, Flow.BOUND, Space.DIRECT), ShapeForm.SCREW, (0.36, 0.40, 0.36),
            "Screw-like: leans forward without much curvature, end effector facing down "
            "(anxiety, unease)",
        ),
        _builtin(
            "spoke-like-hesitant", "Spoke-Like Hesitant", (S, Flow.BOUND, Space.DIRECT),
            ShapeForm.SCREW, (0.36, 0.40, 0.36),
            "Screw-like; Retreating, Spoke-like: linear path with intermittent linear retreats",
            Directional.SPOKE,
        ),
        _builtin(
            "arc-like-hesitant", "Arc-Like Hesitant", (S, Flow.FREE, Space.INDIRECT),
            ShapeForm.SCREW, (0.36, 0.40, 0.36),
            "Screw-like; Retreating, Arc-like: curved path with intermittent arc-like retreats",
            Directional.ARC,
        ),
    )
}  # fmt: skip
"""The paper's six expressions, by name."""


def _term(cls: type[Term], data: Mapping[str, Any], key: str, field: str) -> Any:
    if key not in data:
        raise ExpressionError(f"missing (one of {', '.join(cls.choices())})", field=field)
    value = data[key]
    if not isinstance(value, str):
        raise ExpressionError(f"must be a string (got {value!r})", field=field)
    try:
        term = cls.parse(value)
    except ValueError as exc:
        raise ExpressionError(str(exc), field=field) from None
    if value != term.value:  # the file as its schema has it (schemas/json/expression...)
        raise ExpressionError(f"must be one of {', '.join(cls.choices())} (got {value!r}: "
                              f"write {term.value!r})", field=field)  # fmt: skip
    return term


def _section(data: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    value = data.get(key)
    if not isinstance(value, Mapping):
        raise ExpressionError("missing or not a table", field=key)
    return value


def expression_from_dict(data: Mapping[str, Any]) -> Expression:
    """Build and validate an expression from a parsed file.

    Raises:
        ExpressionError: naming the bad field.
    """
    if not isinstance(data, Mapping):
        raise ExpressionError("the file must hold a table/object at the top level")
    known = {"name", "title", "description", "effort", "shape", "waypoints"}
    for key in data:
        if key not in known:
            raise ExpressionError(f"unknown field (expected {', '.join(sorted(known))})", field=key)
    name = data.get("name")
    if not isinstance(name, str):
        raise ExpressionError("missing or not a string", field="name")
    effort_data = _section(data, "effort")
    for key in effort_data:
        if key not in ("time", "space", "flow", "weight"):
            raise ExpressionError("unknown field", field=f"effort.{key}")
    effort = Effort(
        time=_term(Time, effort_data, "time", "effort.time"),
        space=_term(Space, effort_data, "space", "effort.space"),
        flow=_term(Flow, effort_data, "flow", "effort.flow"),
        weight=_term(Weight, effort_data, "weight", "effort.weight"),
    )
    shape_data = _section(data, "shape")
    for key in shape_data:
        if key not in ("form", "quality", "directional"):
            raise ExpressionError("unknown field", field=f"shape.{key}")
    # "none", as the report prints a take without the quality, is no quality
    quality = (
        _term(ShapeQuality, shape_data, "quality", "shape.quality")
        if shape_data.get("quality") not in (None, "none")
        else None
    )
    directional = (
        _term(Directional, shape_data, "directional", "shape.directional")
        if shape_data.get("directional") not in (None, "none")
        else None
    )
    shape = Shape(
        form=_term(ShapeForm, shape_data, "form", "shape.form"),
        quality=quality,
        directional=directional,
    )
    waypoint_data = _section(data, "waypoints")
    params = []
    for line in "ABC":
        if line not in waypoint_data:
            raise ExpressionError("missing (line parameter u in [0, 1])", field=f"waypoints.{line}")
        u = waypoint_data[line]
        if isinstance(u, bool) or not isinstance(u, int | float):
            raise ExpressionError(
                f"must be a number in [0, 1] (got {u!r})", field=f"waypoints.{line}"
            )
        params.append(float(u))
    for key in waypoint_data:
        if key not in ("A", "B", "C"):
            raise ExpressionError("unknown line (expected A, B, C)", field=f"waypoints.{key}")
    title = data.get("title", name.replace("-", " ").title())
    description = data.get("description", "")
    if not isinstance(title, str):
        raise ExpressionError("must be a string", field="title")
    if not isinstance(description, str):
        raise ExpressionError("must be a string", field="description")
    return Expression(
        name=name,
        title=title,
        effort=effort,
        shape=shape,
        line_params=(params[0], params[1], params[2]),
        description=description,
    )


EXPRESSION_MAX_NODES = 100_000
"""The most values an expression file may hold (walked: YAML aliases count each time)."""


def expression_from_session(data: Mapping[str, Any]) -> Expression:
    """The expression a recording's ``labanrec.session`` metadata stores (built-in or not).

    The record holds :meth:`Expression.as_dict`: the file fields, with the waypoints as
    ``{"order", "line_params": {A, B, C}, "positions_m"}``; this reads it back.

    Raises:
        ExpressionError: naming the bad field.
    """
    if not isinstance(data, Mapping):
        raise ExpressionError("the stored expression is not a table", field="expression")
    fields = {k: v for k, v in data.items() if k in ("name", "title", "description")}
    fields["effort"] = data.get("effort")
    shape = data.get("shape")
    if isinstance(shape, Mapping):
        shape = {k: v for k, v in shape.items() if v is not None}
    fields["shape"] = shape
    waypoints = data.get("waypoints")
    params = waypoints.get("line_params") if isinstance(waypoints, Mapping) else None
    fields["waypoints"] = params
    return expression_from_dict(fields)


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a mapping key given twice (it keeps the last)."""

    def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise DuplicateKey(f"key {key!r} given twice (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_expression_file(path: str | Path) -> Expression:
    """Load a user expression from a TOML, YAML or JSON file.

    Raises:
        ExpressionError: for an unreadable file or a bad field (naming the file and field).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    try:  # bounded before it is parsed (labanrec.io.bounds)
        with open(path, "rb") as stream:
            data_bytes = stream.read(EXPRESSION_FILE_MAX_BYTES + 1)
        if len(data_bytes) > EXPRESSION_FILE_MAX_BYTES:
            raise ExpressionError(f"more than the {EXPRESSION_FILE_MAX_BYTES // 1024} kB an "
                                  "expression file may have", path=path)  # fmt: skip
        text = data_bytes.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ExpressionError(
            f"cannot read: {getattr(exc, 'strerror', None) or exc}", path=path
        ) from None
    try:
        if suffix == ".toml":
            data: Any = tomllib.loads(text)
        elif suffix in (".yaml", ".yml"):
            data = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader
        elif suffix == ".json":
            data = json.loads(text, object_pairs_hook=unique_keys)
        else:
            raise ExpressionError(
                "expression files must end in .toml, .yaml, .yml or .json", path=path
            )
    except ExpressionError:
        raise
    except RecursionError:  # no parser here has a depth option
        raise ExpressionError(f"nests deeper than {MAX_DEPTH} levels", path=path) from None
    except Exception as exc:  # each parser has its own error types
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ExpressionError(f"not valid {suffix[1:].upper()}: {first_line}", path=path) from None
    problem = structure_problem(data, max_nodes=EXPRESSION_MAX_NODES)
    if problem is not None:  # a YAML document of aliases to aliases, say
        raise ExpressionError(problem, path=path)
    try:
        expression = expression_from_dict(data)
    except ExpressionError as exc:
        raise ExpressionError(exc.message, path=path) from None
    builtin = BUILTIN_EXPRESSIONS.get(expression.name)
    settings = (expression.effort, expression.shape, expression.line_params)
    if builtin is not None and settings != (builtin.effort, builtin.shape, builtin.line_params):
        # annotate, --expect and info would read the take as the built-in one's, and
        # (--expect NAME) check it against the built-in's settings
        raise ExpressionError(f"name {expression.name!r} is a built-in expression's, with other "
                              "settings: give yours a name of its own", path=path)  # fmt: skip
    return expression


def get_expression(name_or_path: str | Path) -> Expression:
    """A built-in expression by name, or a user expression from a file path.

    Raises:
        UnknownExpressionError: the name is neither built in nor an existing file.
        ExpressionError: the file is malformed.
    """
    name_or_path = str(name_or_path)  # a Path too (it had been an AttributeError)
    key = name_or_path.strip().lower().replace("_", "-").replace(" ", "-")
    if key in BUILTIN_EXPRESSIONS:
        return BUILTIN_EXPRESSIONS[key]
    candidate = Path(name_or_path)
    if candidate.suffix.lower() in (".toml", ".yaml", ".yml", ".json"):
        if not candidate.exists():
            raise ExpressionError("no such expression file", path=candidate)
        return load_expression_file(candidate)
    if candidate.is_file():  # proud.txt: a file, but not of a kind labanrec reads
        raise ExpressionError("an expression file is .toml, .yaml, .yml or .json: name it so",
                              path=candidate)  # fmt: skip
    raise UnknownExpressionError(name_or_path, tuple(BUILTIN_EXPRESSIONS))
