"""Expressions as data: the paper's table, and user files with clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from labanrec.errors import ExpressionError, UnknownExpressionError
from labanrec.laban.expressions import BUILTIN_EXPRESSIONS, get_expression, load_expression_file

from .conftest import SCHEMAS

# The paper's table (laban-spec.md), transcribed independently of the code.
PAPER_TABLE = {
    "happy": ("sudden", "free", "indirect", "strong", "wall-like", None, None),
    "sad": ("sustained", "bound", "direct", "strong", "ball-like", None, None),
    "angry": ("sudden", "bound", "direct", "strong", "pin-like", None, None),
    "shy": ("sustained", "bound", "direct", "strong", "screw-like", None, None),
    "spoke-like-hesitant": (
        "sustained", "bound", "direct", "strong", "screw-like", "retreating", "spoke-like",
    ),
    "arc-like-hesitant": (
        "sustained", "free", "indirect", "strong", "screw-like", "retreating", "arc-like",
    ),
}  # fmt: skip


def test_builtin_expressions_match_the_paper() -> None:
    """The six expressions carry exactly the paper's Effort and Shape settings."""
    assert set(BUILTIN_EXPRESSIONS) == set(PAPER_TABLE)
    for name, row in PAPER_TABLE.items():
        e = BUILTIN_EXPRESSIONS[name]
        got = (
            e.effort.time.value, e.effort.flow.value, e.effort.space.value,
            e.effort.weight.value, e.shape.form.value,
            e.shape.quality.value if e.shape.quality else None,
            e.shape.directional.value if e.shape.directional else None,
        )  # fmt: skip
        assert got == row, name


def test_waypoints_follow_a_b_c_a() -> None:
    """Every expression visits a point on A, then B, then C, then the start on A."""
    for e in BUILTIN_EXPRESSIONS.values():
        w = e.waypoints_m
        assert w.shape == (4, 3)
        assert (w[0] == w[3]).all()
        assert w[0][1] > w[1][1] > w[2][1]  # A left, B centre, C right (robot's view)


def test_shy_and_spoke_differ_only_by_retreating() -> None:
    """Spoke-Like Hesitant is Shy plus the Retreating quality (the paper's statement)."""
    shy, spoke = BUILTIN_EXPRESSIONS["shy"], BUILTIN_EXPRESSIONS["spoke-like-hesitant"]
    assert shy.effort == spoke.effort and shy.shape.form == spoke.shape.form
    assert shy.line_params == spoke.line_params
    assert shy.shape.quality is None and spoke.shape.quality is not None


GOOD = {
    "name": "proud",
    "effort": {"time": "sudden", "space": "indirect", "flow": "free", "weight": "strong"},
    "shape": {"form": "wall-like"},
    "waypoints": {"A": 0.8, "B": 0.82, "C": 0.8},
}

TOML = """
name = "proud"
[effort]
time = "sudden"
space = "indirect"
flow = "free"
weight = "strong"
[shape]
form = "wall-like"
[waypoints]
A = 0.8
B = 0.82
C = 0.8
"""

YAML = """
name: timid
effort: {time: sustained, space: direct, flow: bound, weight: strong}
shape: {form: screw-like, quality: retreating, directional: spoke-like}
waypoints: {A: 0.3, B: 0.35, C: 0.3}
"""


def test_load_from_toml_yaml_json(tmp_path: Path) -> None:
    """A user expression loads from TOML, YAML and JSON without touching code."""
    (tmp_path / "proud.toml").write_text(TOML)
    (tmp_path / "timid.yaml").write_text(YAML)
    (tmp_path / "proud.json").write_text(json.dumps(GOOD))
    toml_e = get_expression(str(tmp_path / "proud.toml"))
    json_e = load_expression_file(tmp_path / "proud.json")
    assert toml_e == json_e
    assert toml_e.shape.form.value == "wall-like" and toml_e.effort.flow.value == "free"
    timid = load_expression_file(tmp_path / "timid.yaml")
    assert timid.is_hesitant and timid.shape.directional is not None


def test_a_file_taking_a_built_in_name_with_other_settings_is_refused(tmp_path: Path) -> None:
    """An expression file named "happy" with shy's settings: refused, naming the file (its
    take had been read as happy everywhere: info's "Expression: Happy", and --expect happy
    checked it against the built-in's settings). The built-in's own settings under its
    name load, as the built-in."""
    happy = BUILTIN_EXPRESSIONS["happy"]
    same = {"name": "happy", "effort": {k: v.value for k, v in vars(happy.effort).items()},
            "shape": {"form": happy.shape.form.value},
            "waypoints": dict(zip("ABC", happy.line_params, strict=True))}  # fmt: skip
    (tmp_path / "happy.json").write_text(json.dumps(same))
    loaded = load_expression_file(tmp_path / "happy.json")
    assert (loaded.effort, loaded.shape, loaded.line_params) == (
        happy.effort, happy.shape, happy.line_params)  # fmt: skip
    fake = tmp_path / "fake.json"
    fake.write_text(json.dumps({**GOOD, "name": "happy"}))
    with pytest.raises(ExpressionError, match="name 'happy' is a built-in expression's") as err:
        load_expression_file(fake)
    assert err.value.path == str(fake)


def test_a_key_given_twice_is_refused(tmp_path: Path) -> None:
    """YAML and JSON keep the last of a key given twice, unsaid (TOML refuses it): a file
    with 'time' twice is refused, naming the key (YAML its line)."""
    twice = YAML.replace("name: timid\n", "name: timid\nname: bold\n")
    (tmp_path / "twice.yaml").write_text(twice)
    with pytest.raises(ExpressionError, match="key 'name' given twice \\(line 3\\)"):
        load_expression_file(tmp_path / "twice.yaml")
    text = json.dumps(GOOD).replace('"time": ', '"time": "sudden", "time": ', 1)
    (tmp_path / "twice.json").write_text(text)
    with pytest.raises(ExpressionError, match="key 'time' given twice"):
        load_expression_file(tmp_path / "twice.json")
    (tmp_path / "timid.yaml").write_text(YAML)  # the same loaders read a good file
    assert load_expression_file(tmp_path / "timid.yaml").name == "timid"


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"effort": {**GOOD["effort"], "time": "fast"}}, "effort.time"),
        ({"effort": {k: v for k, v in GOOD["effort"].items() if k != "flow"}}, "effort.flow"),
        ({"shape": {"form": "cube"}}, "shape.form"),
        ({"shape": {"form": "screw-like", "quality": "retreating"}}, "shape.directional"),
        ({"waypoints": {"A": 0.8, "B": 1.5, "C": 0.8}}, "waypoints.B"),
        ({"waypoints": {"A": 0.8, "C": 0.8}}, "waypoints.B"),
        ({"waypoints": {"A": "high", "B": 0.5, "C": 0.8}}, "waypoints.A"),
        ({"name": "Bad Name!"}, "name"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_malformed_file_names_the_bad_field(tmp_path: Path, patch: dict, field: str) -> None:
    """A malformed expression file raises an error that names the file and the field."""
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**GOOD, **patch}))
    with pytest.raises(ExpressionError) as info:
        load_expression_file(path)
    assert field in str(info.value) and "bad.json" in str(info.value)


def test_a_value_is_read_as_its_schema_spells_it(tmp_path: Path) -> None:
    """The schema's values are lower case, a form's with its '-like': 'SUDDEN' or 'Wall'
    in a file is refused, with the spelling to write (it had been read, so a file labanrec
    took failed the schema that documents it)."""
    schema = json.loads((SCHEMAS / "json" / "expression.schema.json").read_text())
    for section, key, value, spelled in (("effort", "time", "SUDDEN", "sudden"),
                                         ("shape", "form", "Wall", "wall-like"),
                                         ("effort", "flow", "free ", "free")):  # fmt: skip
        data = {**GOOD, section: {**GOOD[section], key: value}}
        path = tmp_path / "upper.json"
        path.write_text(json.dumps(data))
        with pytest.raises(ExpressionError, match=f"{section}.{key}: .*write '{spelled}'"):
            load_expression_file(path)
        assert not jsonschema.Draft202012Validator(schema).is_valid(data)
        data[section][key] = spelled  # the spelling named: read, and valid
        path.write_text(json.dumps(data))
        assert load_expression_file(path).name == "proud"
        assert jsonschema.Draft202012Validator(schema).is_valid(data)


def test_unparseable_and_unknown(tmp_path: Path) -> None:
    """Broken syntax and unknown names give one-line errors listing what is valid."""
    path = tmp_path / "broken.toml"
    path.write_text("name = [unclosed")
    with pytest.raises(ExpressionError, match="not valid TOML"):
        load_expression_file(path)
    with pytest.raises(UnknownExpressionError) as info:
        get_expression("joyful")
    assert "happy" in str(info.value) and "\n" not in str(info.value)
