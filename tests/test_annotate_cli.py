"""`labanrec annotate`: exit codes, the annotated file, and bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from labanrec import robot
from labanrec.io import mcapfile
from labanrec.io.mcapfile import RecordingWriter
from labanrec.laban.vocabulary import Time

from .conftest import RECORDINGS, SCHEMAS
from .incli import Ran, run


def _run(*args: str) -> Ran:
    return run("annotate", *args)


def _one_line(proc: Ran) -> str:
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.fixture
def shy(tmp_path: Path) -> Path:
    """A copy of the shipped Shy recording in a scratch folder."""
    return Path(shutil.copy(RECORDINGS / "shy.mcap", tmp_path / "shy.mcap"))


def test_annotate_writes_the_annotated_file(shy: Path) -> None:
    """Exit 0; input untouched; output holds all input records, labels and metadata."""
    before = shy.read_bytes()
    proc = _run(str(shy))
    assert proc.returncode == 0, proc.stderr
    assert "check shy: ok" in proc.stdout
    assert shy.read_bytes() == before
    out = shy.with_name("shy.annotated.mcap")
    source, annotated = mcapfile.summary(shy), mcapfile.summary(out)
    assert source.statistics is not None and annotated.statistics is not None
    topics = {c.topic for c in annotated.channels.values()}
    assert {c.topic for c in source.channels.values()} | {
        "/laban/annotation",
        "/laban/log",
    } == topics
    for cid, channel in source.channels.items():
        new_id = next(c.id for c in annotated.channels.values() if c.topic == channel.topic)
        assert (
            annotated.statistics.channel_message_counts[new_id]
            == source.statistics.channel_message_counts[cid]
        )
    meta = mcapfile.read_metadata(out)
    assert "labanrec.session" in meta
    schema = json.loads((SCHEMAS / "json" / "labanrec.annotation.schema.json").read_text())
    jsonschema.validate(meta["labanrec.annotation"], schema)
    assert meta["labanrec.annotation"]["passed"] is True
    message_schema = json.loads((SCHEMAS / "json" / "laban.annotation.schema.json").read_text())
    from mcap.reader import make_reader

    kinds = set()
    with open(out, "rb") as stream:
        for _s, _c, message in make_reader(stream).iter_messages(topics=["/laban/annotation"]):
            payload = json.loads(message.data)
            jsonschema.validate(payload, message_schema)
            assert message.log_time == payload["start_ns"]
            kinds.add(payload["kind"])
    assert kinds == {"label", "movement", "waypoint"}
    # The same ranges as rcl_interfaces/msg/Log lines (what Rerun and Foxglove show as a
    # log): one at each range's start, one at each movement's end, and the check; read here
    # by rosbags, which knows the type from ROS 2 Humble, not from labanrec.
    from rosbags.highlevel import AnyReader

    annotation = mcapfile.read_metadata(out)["labanrec.annotation"]
    with AnyReader([out]) as reader:
        connections = [c for c in reader.connections if c.topic == "/laban/log"]
        assert [c.msgtype for c in connections] == ["rcl_interfaces/msg/Log"]
        lines = [(t, reader.deserialize(raw, c.msgtype))
                 for c, t, raw in reader.messages(connections=connections)]  # fmt: skip
    texts = [m.msg for _, m in lines]
    assert sum(t.startswith("movement ") for t in texts) == annotation["movements"] == 3
    assert sum(t.startswith("end of movement ") for t in texts) == 3
    assert sum(t.startswith(("time ", "space ", "flow ", "weight ")) for t in texts) >= 4
    assert texts[-1] == "check: matches shy" and lines[-1][1].level == 20
    assert all(m.name == "labanrec.annotate" for _, m in lines)
    assert all(t == m.stamp.sec * 1_000_000_000 + m.stamp.nanosec for t, m in lines)
    assert [t for t, _ in lines] == sorted(t for t, _ in lines)
    t_in, js_in = mcapfile.read_joint_states(shy)
    t_out, js_out = mcapfile.read_joint_states(out)
    assert np.array_equal(t_in, t_out) and np.array_equal(js_in.position, js_out.position)


def test_expect_mismatch_exits_one_and_lists_violations(shy: Path) -> None:
    """--expect of another expression exits 1 and names each violated feature."""
    proc = _run(str(shy), "--expect", "happy", "--no-write", "--json")
    assert proc.returncode == 1
    report = json.loads(proc.stdout)
    assert report["passed"] is False
    assert {v["feature"] for v in report["violations"]} == {"time", "space", "flow", "shape_form"}
    assert report["best_matches"][0]["expression"] == "shy"
    assert not shy.with_name("shy.annotated.mcap").exists()


def test_existing_output_needs_force(shy: Path) -> None:
    """An existing annotated file is not overwritten without --force."""
    out = shy.with_name("shy.annotated.mcap")
    out.write_bytes(b"keep")
    proc = _run(str(shy))
    assert proc.returncode == 2 and "--force" in _one_line(proc)
    assert out.read_bytes() == b"keep"
    assert _run(str(shy), "--force").returncode == 0


def test_an_output_that_is_the_input_is_named_so_not_sent_to_force(shy: Path) -> None:
    """``-o`` the input itself: the refusal says so (it had said "use --force", which was
    then refused as the input)."""
    proc = _run(str(shy), "-o", str(shy))
    assert proc.returncode == 2
    line = _one_line(proc)
    assert "the output would overwrite the input" in line and "--force" not in line, line


def test_thresholds_override(shy: Path, tmp_path: Path) -> None:
    """A thresholds file overrides the table: an absurd Time threshold flips the label."""
    table = tmp_path / "th.toml"
    table.write_text("sudden_mean_speed_m_s = 0.01\n")
    proc = _run(str(shy), "--thresholds", str(table), "--no-write", "--json")
    assert proc.returncode == 1
    assert json.loads(proc.stdout)["labels"]["time"]["value"] == "sudden"
    table.write_text("no_such_threshold = 1\n")
    proc = _run(str(shy), "--thresholds", str(table), "--no-write")
    assert proc.returncode == 2 and "no_such_threshold" in _one_line(proc)


@pytest.mark.parametrize(
    ("entry", "error"),
    [
        ("sudden_mean_speed_m_s = nan", "sudden_mean_speed_m_s: must be a finite number"),
        ("sudden_mean_speed_m_s = inf", "sudden_mean_speed_m_s: must be a finite number"),
        ("sudden_mean_speed_m_s = -1", "sudden_mean_speed_m_s: must be more than 0"),
        ("free_min_waypoints = 2.5", "free_min_waypoints: must be a whole number of waypoints"),
        ("static_min_form_share = 1.5", "static_min_form_share: must be a share in (0, 1]"),
        ("time_uncertain_m_s = -0.5", "time_uncertain_m_s: must be 0 or more"),
    ],
)
def test_a_threshold_no_label_can_rest_on_is_refused(
    shy: Path, tmp_path: Path, entry: str, error: str
) -> None:
    """NaN, inf, a negative speed, a fractional waypoint count (2.5 read as 1.5, two
    waypoints labelled Free), a share over 1: exit 2 naming the file and the key (they were
    accepted: 'margin +nan', invalid --json, exit 0)."""
    table = tmp_path / "th.toml"
    table.write_text(entry + "\n")
    proc = _run(str(shy), "--thresholds", str(table), "--no-write", "--json")
    assert proc.returncode == 2 and proc.stdout == ""
    line = _one_line(proc)
    assert line.startswith(f"labanrec: error: {table}: ") and error in line, line


def test_a_threshold_given_twice_in_a_json_file_is_refused(shy: Path, tmp_path: Path) -> None:
    """JSON keeps the last of two equal keys, unsaid (0.3 was used, the label flipped, exit
    1); the thresholds file is refused, naming the key, as expression files are."""
    table = tmp_path / "th.json"
    table.write_text('{"sudden_mean_speed_m_s": 0.28, "sudden_mean_speed_m_s": 0.3}')
    proc = _run(str(shy), "--thresholds", str(table), "--no-write", "--json")
    assert proc.returncode == 2 and proc.stdout == ""
    line = _one_line(proc)
    assert line.startswith(f"labanrec: error: {table}: ") and "given twice" in line, line


@pytest.mark.parametrize(
    ("name", "text", "error"),
    [
        ("deep.json", "[" * 100_000 + "]" * 100_000, "nested too deep"),
        ("deep.toml", "a = " + "[" * 100_000 + "]" * 100_000, "nested too deep"),
        ("th.yaml", "sudden_mean_speed_m_s: 0.3\n", "a thresholds file is TOML (.toml) or JSON"),
    ],
)
def test_a_thresholds_file_that_cannot_be_read_is_one_line(
    shy: Path, tmp_path: Path, name: str, text: str, error: str
) -> None:
    """A file nested too deep for the parsers had been an internal error (exit 3, a
    RecursionError); a YAML file had been read as JSON ("Expecting value")."""
    table = tmp_path / name
    table.write_text(text)
    proc = _run(str(shy), "--thresholds", str(table), "--no-write")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    line = _one_line(proc)
    assert line.startswith(f"labanrec: error: {table}: ") and error in line, line


def test_thresholds_that_find_no_movement_are_named_not_the_recording(
    shy: Path, tmp_path: Path
) -> None:
    """stop_speed_ratio 1.0 (every sample a stop): the error had blamed the take ("the end
    effector does not move"); it names the thresholds given."""
    table = tmp_path / "th.toml"
    table.write_text("stop_speed_ratio = 1.0\n")
    proc = _run(str(shy), "--thresholds", str(table), "--no-write")
    assert proc.returncode == 2
    line = _one_line(proc)
    assert "no movement found with the thresholds given (stop_speed_ratio 1)" in line, line
    assert "does not move" not in line


def _write_joint_file(path: Path, names, q, stamps_ns) -> None:  # type: ignore[no-untyped-def]
    with RecordingWriter(path) as writer:
        writer.write_joint_states("/joint_states", stamps_ns, names, q)


def test_fr3_names_and_extra_joints(tmp_path: Path) -> None:
    """Joints renamed fr3_jointN, with an extra joint, give the same labels."""
    _, batch = mcapfile.read_joint_states(RECORDINGS / "angry.mcap")
    q = np.hstack([batch.position[:, :7], np.zeros((len(batch), 1))])
    names = [f"fr3_joint{i}" for i in range(1, 8)] + ["conveyor"]
    path = tmp_path / "fr3.mcap"
    _write_joint_file(path, names, q, batch.stamps_ns)
    proc = _run(str(path), "--expect", "angry", "--no-write", "--json")
    report = json.loads(proc.stdout)
    assert proc.returncode == 0, report["violations"]


def test_two_arms_in_one_message_need_joints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A dual-arm JointState (left_panda_*, right_panda_*): no arm is picked for the user
    (it was one of the two, by the order of a set); --joints picks one, its own fingers
    with it."""
    from labanrec.cli import main
    from labanrec.io.recording import read_recording

    _, batch = mcapfile.read_joint_states(RECORDINGS / "angry.mcap")
    left, right = batch.position, batch.position.copy()
    right[:, 7:] = 0.01  # the right gripper nearly closed, the left one as recorded
    names = [f"{side}_{n}" for side in ("left", "right") for n in robot.JOINT_NAMES]
    path = tmp_path / "dual.mcap"
    _write_joint_file(path, names, np.hstack([left, right]), batch.stamps_ns)
    assert main(["annotate", str(path), "--no-write"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("the messages name the joints of 2 arms (left_panda_joint1, "
                        "right_panda_joint1); choose one with --joints")  # fmt: skip
    joints = [f"right_{n}" for n in robot.ARM_JOINT_NAMES]
    chosen = read_recording(path, joints=joints).trajectory
    np.testing.assert_array_equal(chosen.q_rad, right[:, :7])
    np.testing.assert_array_equal(chosen.finger_m, right[:, 7:])
    assert main(["annotate", str(path), "--no-write", "--expect", "angry",
                 "--joints", ",".join(joints)]) == 0  # fmt: skip


def _bad_files(tmp_path: Path) -> dict[str, Path]:
    _, batch = mcapfile.read_joint_states(RECORDINGS / "angry.mcap")
    files = {}
    files["not an MCAP"] = tmp_path / "text.mcap"
    files["not an MCAP"].write_text("hello, world\n")
    data = (RECORDINGS / "angry.mcap").read_bytes()
    files["truncated"] = tmp_path / "truncated.mcap"
    files["truncated"].write_bytes(data[: len(data) // 2])
    files["no JointState"] = tmp_path / "nojoints.mcap"
    with RecordingWriter(files["no JointState"]) as writer:
        writer.write("/chatter", "std_msgs/msg/String", {"data": "hi"}, 1)
    files["six joints"] = tmp_path / "six.mcap"
    _write_joint_file(files["six joints"], robot.ARM_JOINT_NAMES[:6],
                      batch.position[:, :6], batch.stamps_ns)  # fmt: skip
    nan = batch.position.copy()
    nan[100, 2] = np.nan
    files["NaN"] = tmp_path / "nan.mcap"
    _write_joint_file(files["NaN"], robot.JOINT_NAMES, nan, batch.stamps_ns)
    backwards = batch.stamps_ns + 10_000_000_000
    backwards[200:] -= 500_000_000
    files["time backwards"] = tmp_path / "backwards.mcap"
    _write_joint_file(files["time backwards"], robot.JOINT_NAMES, batch.position, backwards)
    return files


def test_bad_input_exits_two_with_one_line(tmp_path: Path) -> None:
    """Each unusable file gives exit 2, one line naming the file, and nothing written."""
    for problem, path in _bad_files(tmp_path).items():
        before = sorted(p.name for p in tmp_path.iterdir())
        proc = _run(str(path))
        assert proc.returncode == 2, (problem, proc.stdout, proc.stderr)
        line = _one_line(proc)
        assert str(path) in line, (problem, line)
        assert sorted(p.name for p in tmp_path.iterdir()) == before, problem


def test_joints_named_twice_or_a_finger_as_a_joint_are_refused(shy: Path) -> None:
    """--joints naming one joint twice (joint 2 read from joint 1's column: Ball-like,
    exit 1) or a finger as joint 7 (metres read as radians, exit 0): exit 2, one line."""
    arm = [f"panda_joint{i}" for i in range(1, 8)]
    for joints, error in (
        ([arm[0], *arm[:1], *arm[2:]], "--joints names panda_joint1 more than once"),
        ([*arm[:6], "panda_finger_joint1"], "--joints names panda_finger_joint1, a held joint"),
    ):
        proc = _run(str(shy), "--joints", ",".join(joints), "--no-write")
        assert proc.returncode == 2 and error in _one_line(proc), proc.stderr


def test_a_retimed_take_is_checked_under_a_name_that_says_so(tmp_path: Path) -> None:
    """Shy made Sudden reads 'check shy, retimed: time sudden: ok' (it read 'check shy: ok'
    for a Sudden take, and --json's expected said 'shy')."""
    from labanrec.motion.retime import RetimeRequest, retime

    out = tmp_path / "shy-sudden.mcap"
    retime(RECORDINGS / "shy.mcap", out, RetimeRequest(time=Time.SUDDEN))
    proc = _run(str(out), "--no-write", "--json")
    assert (
        proc.returncode == 0 and json.loads(proc.stdout)["expected"] == "shy, retimed: time sudden"
    )
    assert "check shy, retimed: time sudden: ok" in _run(str(out), "--no-write").stdout


def test_an_empty_expect_or_joints_and_a_shape_of_none(shy: Path, tmp_path: Path) -> None:
    """--expect "" and --joints "" were taken as not given (the file's own expression was
    checked); they are refused. An expression file may write quality = "none" and
    directional = "none", as the report prints a take without them (it was refused)."""
    for option in ("--expect", "--joints"):
        proc = _run(str(shy), option, "", "--no-write")
        assert proc.returncode == 2 and f"{option} names no" in _one_line(proc)
    plain = tmp_path / "plain.toml"
    plain.write_text('name = "plain"\n[effort]\ntime = "sustained"\nspace = "indirect"\n'
                     'flow = "bound"\nweight = "light"\n[shape]\nform = "screw-like"\n'
                     'quality = "none"\ndirectional = "none"\n[waypoints]\nA = 0.7\nB = 0.7\n'
                     "C = 0.7\n")  # fmt: skip
    from labanrec.laban.expressions import load_expression_file

    expression = load_expression_file(plain)
    assert expression.shape.quality is None and expression.shape.directional is None


def test_a_joint_named_twice_is_named(tmp_path: Path) -> None:
    """JointState names panda_joint1..6 then panda_joint1 again: the error said joint 7
    was missing, not that joint 1 was named twice."""
    from labanrec.errors import InputError
    from labanrec.io.recording import read_recording

    _, batch = mcapfile.read_joint_states(RECORDINGS / "angry.mcap")
    names = [f"panda_joint{i}" for i in range(1, 7)] + ["panda_joint1"]
    path = tmp_path / "twice.mcap"
    _write_joint_file(path, names, batch.position[:, :7], batch.stamps_ns)
    with pytest.raises(InputError, match="name panda_joint1 more than once"):
        read_recording(path)
