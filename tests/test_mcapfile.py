"""Tests of the recording writer and reader helpers (labanrec.mcapfile, labanrec.ros2msg)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from labanrec import mcapfile, ros2msg
from labanrec.errors import InputError, OutputExistsError, RecordingFormatError
from labanrec.mcapfile import RecordingWriter, read_joint_states, read_metadata, summary

PANDA = [f"panda_joint{k}" for k in range(1, 8)]
STAMP0_NS = 1_700_000_000_000_000_000


def _joint_data(n: int = 120) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(n)
    stamps = STAMP0_NS + np.arange(n, dtype=np.int64) * 1_000_000
    return stamps, rng.normal(size=(n, 7)), rng.normal(size=(n, 7))


def _tf_message(stamp_ns: int) -> dict[str, Any]:
    return {
        "transforms": [
            {
                "header": {
                    "stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9},
                    "frame_id": "world",
                },
                "child_frame_id": "panda_link0",
                "transform": {
                    "translation": {"x": 0.1, "y": -0.2, "z": 0.3},
                    "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                },
            }
        ]
    }


def _marker_array() -> dict[str, Any]:
    return {
        "markers": [
            {
                "header": {"frame_id": "world"},
                "ns": "lines",
                "id": 2,
                "type": 4,
                "pose": {"position": {"x": 0.5}},
                "scale": {"x": 0.01},
                "color": {"r": 0.3, "g": 0.75, "b": 0.35, "a": 1.0},
                "points": [{"x": 0.3, "z": 0.12}, {"x": 0.62, "z": 0.92}],
                "text": "B",
            }
        ]
    }


def _write_sample(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    stamps, position, velocity = _joint_data()
    with RecordingWriter(path) as writer:
        writer.write_joint_states("/joint_states", stamps, PANDA, position, velocity)
        writer.write("/tf_static", "tf2_msgs/msg/TFMessage", _tf_message(STAMP0_NS), STAMP0_NS)
        writer.write("/markers", "visualization_msgs/msg/MarkerArray", _marker_array(), STAMP0_NS)
        writer.write(
            "/ee_pose",
            "geometry_msgs/msg/PoseStamped",
            {"header": {"frame_id": "world"}, "pose": {"position": {"x": 0.4}}},
            STAMP0_NS + 5,
        )
        writer.write(
            "/ee_wrench",
            "geometry_msgs/msg/WrenchStamped",
            {"wrench": {"force": {"z": -9.81}, "torque": {"x": 0.5}}},
            STAMP0_NS + 6,
        )
        writer.write(
            "/waypoints",
            "geometry_msgs/msg/PoseArray",
            {"poses": [{"position": {"x": 1.0}}, {"position": {"y": 2.0}}]},
            STAMP0_NS + 7,
        )
        writer.write("/status", "std_msgs/msg/String", {"data": "recording"}, STAMP0_NS + 8)
        assert writer.message_count == len(stamps) + 6
    return stamps, position, velocity


# --------------------------------------------------------------------------- schemas


@pytest.mark.parametrize("type_name", ros2msg.available_types())
def test_schema_files_match_rosbags_humble(type_name: str) -> None:
    """Each shipped definition parses to exactly rosbags' ROS 2 Humble field definitions."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    humble = get_typestore(Stores.ROS2_HUMBLE)
    text = ros2msg.message_definition(type_name)
    assert "#" not in text
    types = get_types_from_msg(text, type_name)
    assert type_name in types
    for name, fielddefs in types.items():
        assert fielddefs == humble.fielddefs[name], name


def test_shipped_types() -> None:
    """The seven top-level types labanrec writes all have a definition file."""
    assert set(ros2msg.available_types()) == {
        "sensor_msgs/msg/JointState",
        "std_msgs/msg/String",
        "tf2_msgs/msg/TFMessage",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/WrenchStamped",
        "geometry_msgs/msg/PoseArray",
        "visualization_msgs/msg/MarkerArray",
    }
    assert ros2msg.message_definition("std_msgs/String") == "string data\n"


def test_dependency_separators() -> None:
    """Dependencies follow a line of 80 '=' and an 'MSG: pkg/Type' line."""
    text = ros2msg.message_definition("sensor_msgs/msg/JointState")
    sections = text.split("=" * 80 + "\n")
    assert [s.splitlines()[0] for s in sections[1:]] == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
    ]


@pytest.mark.parametrize("name", ["nope_msgs/msg/Nothing", "../../etc/passwd", "std_msgs"])
def test_unknown_type_is_a_clear_key_error(name: str) -> None:
    """An unknown or malformed type name raises an InputError that is also a KeyError."""
    with pytest.raises(ros2msg.UnknownMessageTypeError) as info:
        ros2msg.message_definition(name)
    assert isinstance(info.value, KeyError)
    assert isinstance(info.value, InputError)
    assert str(info.value).startswith(f"no message definition for ROS 2 type {name!r}")


# --------------------------------------------------------------------------- writer


def test_refuses_existing_file_without_force(tmp_path: Path) -> None:
    """An existing output is refused (message names it and --force) and nothing is created."""
    out = tmp_path / "take.mcap"
    out.write_bytes(b"keep me")
    with pytest.raises(OutputExistsError) as info:
        RecordingWriter(out)
    assert str(out) in str(info.value)
    assert "--force" in str(info.value)
    assert out.read_bytes() == b"keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.mcap"]


def test_force_overwrites(tmp_path: Path) -> None:
    """With force, an existing output is replaced by the new recording."""
    out = tmp_path / "take.mcap"
    out.write_bytes(b"old")
    with RecordingWriter(out, force=True) as writer:
        writer.write("/status", "std_msgs/msg/String", {"data": "x"}, 1)
    assert out.read_bytes().startswith(b"\x89MCAP0\r\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.mcap"]


def test_missing_output_directory(tmp_path: Path) -> None:
    """A missing parent directory raises InputError naming it, creating nothing."""
    folder = tmp_path / "missing"
    with pytest.raises(InputError) as info:
        RecordingWriter(folder / "take.mcap")
    assert str(folder) in str(info.value)
    assert not folder.exists()


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_output_directory(tmp_path: Path) -> None:
    """A read-only parent directory raises InputError naming it."""
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(InputError, match="not writable"):
            RecordingWriter(folder / "take.mcap")
    finally:
        folder.chmod(0o755)


def test_output_is_a_directory(tmp_path: Path) -> None:
    """A directory as output path is refused even with force."""
    with pytest.raises(InputError, match="directory"):
        RecordingWriter(tmp_path, force=True)


def test_writes_to_hidden_temp_file_until_finished(tmp_path: Path) -> None:
    """While recording only '.<name>.<random>.tmp' exists; finish moves it to the output."""
    out = tmp_path / "take.mcap"
    writer = RecordingWriter(out)
    writer.write("/status", "std_msgs/msg/String", {"data": "x"}, 1)
    (temp,) = tmp_path.iterdir()
    assert temp == writer.temp_path
    assert temp.name.startswith(".take.mcap.") and temp.name.endswith(".tmp")
    assert not out.exists()
    writer.finish()
    writer.finish()  # a second call does nothing
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.mcap"]
    with pytest.raises(RuntimeError):
        writer.write("/status", "std_msgs/msg/String", {"data": "y"}, 2)


def test_abort_leaves_nothing(tmp_path: Path) -> None:
    """abort() removes the temporary file, and is safe to call twice (and finish is refused)."""
    writer = RecordingWriter(tmp_path / "take.mcap")
    writer.write("/status", "std_msgs/msg/String", {"data": "x"}, 1)
    writer.abort()
    writer.abort()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError):
        writer.finish()


def test_exception_in_context_aborts(tmp_path: Path) -> None:
    """An ordinary exception inside the with block leaves no file at all."""
    with pytest.raises(ZeroDivisionError), RecordingWriter(tmp_path / "take.mcap") as writer:
        writer.write("/status", "std_msgs/msg/String", {"data": "x"}, 1)
        _ = 1 / 0
    assert list(tmp_path.iterdir()) == []


def test_keyboard_interrupt_keeps_a_valid_file(tmp_path: Path) -> None:
    """Ctrl-C inside the with block finishes the file with what was written, then re-raises."""
    out = tmp_path / "take.mcap"
    stamps, position, _ = _joint_data(50)
    with pytest.raises(KeyboardInterrupt), RecordingWriter(out) as writer:
        writer.write_joint_states("/joint_states", stamps[:30], PANDA, position[:30])
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.mcap"]
    log_times, batch = read_joint_states(out)
    np.testing.assert_array_equal(log_times, stamps[:30])
    np.testing.assert_array_equal(batch.position, position[:30])
    assert summary(out).statistics is not None


def test_file_layout_follows_ros2_profile(tmp_path: Path) -> None:
    """Header profile ros2; ros2msg/cdr channels with offered QoS; zstd chunks; statistics."""
    from rosbags.rosbag2.metadata import parse_qos

    out = tmp_path / "take.mcap"
    stamps, _, _ = _write_sample(out)
    with out.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        found = reader.get_summary()
        assert found is not None
        assert found.statistics is not None
        assert found.statistics.message_count == len(stamps) + 6
        assert {c.compression for c in found.chunk_indexes} == {"zstd"}
        for channel in found.channels.values():
            schema = found.schemas[channel.schema_id]
            assert schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            assert schema.data.decode() == ros2msg.message_definition(schema.name)
            (qos,) = parse_qos(channel.metadata["offered_qos_profiles"])
            assert qos.reliability.name == "RELIABLE"
        sequences = [m.sequence for _, c, m in reader.iter_messages(topics=["/joint_states"])]
        assert sequences == list(range(len(stamps)))
        for _, _, message in reader.iter_messages(topics=["/joint_states"]):
            assert message.log_time == message.publish_time


def test_latched_channel_is_transient_local(tmp_path: Path) -> None:
    """channel(..., latched=True) records a transient-local publisher."""
    from rosbags.rosbag2.metadata import parse_qos

    out = tmp_path / "take.mcap"
    with RecordingWriter(out) as writer:
        first = writer.channel("/tf_static", "tf2_msgs/msg/TFMessage", latched=True)
        assert writer.channel("/tf_static", "tf2_msgs/TFMessage") == first
        writer.write("/tf_static", "tf2_msgs/msg/TFMessage", _tf_message(5), 5)
    (channel,) = summary(out).channels.values()
    (qos,) = parse_qos(channel.metadata["offered_qos_profiles"])
    assert qos.durability.name == "TRANSIENT_LOCAL"


def test_topic_type_conflict_is_refused(tmp_path: Path) -> None:
    """Registering a topic again with another type raises InputError."""
    with RecordingWriter(tmp_path / "take.mcap") as writer:
        writer.channel("/status", "std_msgs/msg/String")
        with pytest.raises(InputError, match="already registered"):
            writer.channel("/status", "geometry_msgs/msg/PoseStamped")
        with pytest.raises(InputError, match="already registered"):
            writer.json_channel("/status", "x", {"type": "object"})


def test_bad_message_is_an_input_error(tmp_path: Path) -> None:
    """A dict that does not fit the type raises InputError, not a serializer exception."""
    with RecordingWriter(tmp_path / "take.mcap") as writer:
        with pytest.raises(InputError):
            writer.write("/status", "std_msgs/msg/String", {"data": "x"}, -1)
        with pytest.raises(InputError):
            writer.write("/pose", "geometry_msgs/msg/PoseArray", {"poses": 3}, 1)


def test_read_back_with_mcap_ros2(tmp_path: Path) -> None:
    """mcap_ros2.reader.read_ros2_messages decodes every message with the written values."""
    out = tmp_path / "take.mcap"
    stamps, position, velocity = _write_sample(out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # mcap_ros2.reader is deprecated
        from mcap_ros2.reader import read_ros2_messages

        messages = list(read_ros2_messages(str(out)))
    by_topic: dict[str, list[Any]] = {}
    for item in messages:
        by_topic.setdefault(item.channel.topic, []).append(item.ros_msg)
    joint_states = by_topic["/joint_states"]
    assert len(joint_states) == len(stamps)
    for k, msg in enumerate(joint_states):
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamps[k]
        assert msg.name == PANDA
        assert list(msg.position) == position[k].tolist()
        assert list(msg.velocity) == velocity[k].tolist()
        assert list(msg.effort) == []
    (tf,) = by_topic["/tf_static"]
    assert tf.transforms[0].child_frame_id == "panda_link0"
    assert tf.transforms[0].transform.translation.y == -0.2
    (markers,) = by_topic["/markers"]
    marker = markers.markers[0]
    assert (marker.ns, marker.id, marker.type, marker.text) == ("lines", 2, 4, "B")
    assert [p.z for p in marker.points] == [0.12, 0.92]
    assert marker.pose.orientation.w == 1.0  # the Quaternion default
    assert by_topic["/ee_wrench"][0].wrench.force.z == -9.81
    assert [p.position.y for p in by_topic["/waypoints"][0].poses] == [0.0, 2.0]
    assert by_topic["/status"][0].data == "recording"


def test_read_back_with_rosbags(tmp_path: Path) -> None:
    """rosbags' AnyReader opens the .mcap file and deserialises every message."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / "take.mcap"
    stamps, position, velocity = _write_sample(out)
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/joint_states"] == "sensor_msgs/msg/JointState"
        assert types["/markers"] == "visualization_msgs/msg/MarkerArray"
        decoded: dict[str, list[Any]] = {}
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            decoded.setdefault(connection.topic, []).append((timestamp, msg))
    joint_states = decoded["/joint_states"]
    assert [t for t, _ in joint_states] == stamps.tolist()
    np.testing.assert_array_equal(np.array([m.position for _, m in joint_states]), position)
    np.testing.assert_array_equal(np.array([m.velocity for _, m in joint_states]), velocity)
    assert decoded["/markers"][0][1].markers[0].color.g == pytest.approx(0.75)
    assert decoded["/tf_static"][0][1].transforms[0].header.frame_id == "world"
    assert decoded["/status"][0][1].data == "recording"


@pytest.mark.xfail(
    reason="rosbags 0.11 cannot open MCAP files with a 'jsonschema' schema (KeyError)",
    strict=False,
)
def test_rosbags_reads_files_with_json_channels(tmp_path: Path) -> None:
    """rosbags opens a recording that also has a JSON channel (known to fail with 0.11)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / "take.mcap"
    with RecordingWriter(out) as writer:
        writer.write("/status", "std_msgs/msg/String", {"data": "x"}, 1)
        writer.write_json("/events", "labanrec.Event", {"type": "object"}, {"a": 1}, 2)
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        assert {c.topic for c in reader.connections} == {"/status", "/events"}


def test_json_channel_round_trip(tmp_path: Path) -> None:
    """JSON messages come back equal, on a jsonschema/json channel with the schema stored."""
    out = tmp_path / "take.mcap"
    schema = {"type": "object", "properties": {"label": {"type": "string"}}}
    events = [
        {"label": "start", "line": "A", "u": 0.25},
        {"label": "stop", "values": np.array([1.0, 2.5]), "count": np.int64(3)},
    ]
    with RecordingWriter(out) as writer:
        for k, event in enumerate(events):
            writer.write_json("/labanrec/events", "labanrec.Event", schema, event, 10 + k)
        with pytest.raises(InputError, match="JSON"):
            writer.write_json("/labanrec/events", "labanrec.Event", schema, {"x": float("nan")}, 1)
    with out.open("rb") as stream:
        reader = make_reader(stream)
        items = list(reader.iter_messages(topics=["/labanrec/events"]))
    assert [json.loads(m.data) for _, _, m in items] == [
        {"label": "start", "line": "A", "u": 0.25},
        {"label": "stop", "values": [1.0, 2.5], "count": 3},
    ]
    schema_record, channel, _ = items[0]
    assert schema_record is not None
    assert (schema_record.name, schema_record.encoding) == ("labanrec.Event", "jsonschema")
    assert json.loads(schema_record.data) == schema
    assert channel.message_encoding == "json"
    assert [m.log_time for _, _, m in items] == [10, 11]


def test_metadata_round_trip(tmp_path: Path) -> None:
    """Metadata values are stored as JSON text and read_metadata decodes them."""
    out = tmp_path / "take.mcap"
    values = {
        "expression": "wring",
        "rate_hz": 1000,
        "lines": ["A", "B", "C"],
        "nested": {"u": 0.5, "ok": True, "none": None},
        "q_rad": np.array([0.0, -0.785]),
    }
    with RecordingWriter(out) as writer:
        writer.add_metadata("labanrec", values)
        writer.add_metadata("robot", {"name": "panda"})
        with pytest.raises(InputError):
            writer.add_metadata("bad", {"x": object()})
    assert read_metadata(out) == {
        "labanrec": {**values, "q_rad": [0.0, -0.785]},
        "robot": {"name": "panda"},
    }
    with out.open("rb") as stream:
        raw = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert raw["labanrec"]["expression"] == '"wring"'


# --------------------------------------------------------------------------- reader


def test_read_joint_states(tmp_path: Path) -> None:
    """read_joint_states returns the log times and the decoded batch in log-time order."""
    out = tmp_path / "take.mcap"
    stamps, position, velocity = _write_sample(out)
    log_times, batch = read_joint_states(out)
    np.testing.assert_array_equal(log_times, stamps)
    np.testing.assert_array_equal(batch.stamps_ns, stamps)
    np.testing.assert_array_equal(batch.position, position)
    np.testing.assert_array_equal(batch.velocity, velocity)
    assert batch.names == tuple(PANDA)


def test_read_joint_states_sorts_by_log_time(tmp_path: Path) -> None:
    """Messages written out of order come back sorted by log time."""
    out = tmp_path / "take.mcap"
    stamps, position, _ = _joint_data(10)
    order = np.array([3, 1, 0, 2, 9, 8, 4, 5, 7, 6])
    with RecordingWriter(out) as writer:
        writer.write_joint_states("/joint_states", stamps[order], PANDA, position[order])
    log_times, batch = read_joint_states(out)
    np.testing.assert_array_equal(log_times, stamps)
    np.testing.assert_array_equal(batch.position, position)


def test_missing_topic_lists_joint_state_channels(tmp_path: Path) -> None:
    """Asking for a missing topic names the file and lists the JointState channels."""
    out = tmp_path / "take.mcap"
    _write_sample(out)
    with pytest.raises(RecordingFormatError) as info:
        read_joint_states(out, "/robot/joint_states")
    message = str(info.value)
    assert str(out) in message
    assert "'/robot/joint_states'" in message
    assert "JointState channels: /joint_states" in message


def test_wrong_type_topic_is_refused(tmp_path: Path) -> None:
    """A topic of another type raises RecordingFormatError naming the type."""
    out = tmp_path / "take.mcap"
    _write_sample(out)
    with pytest.raises(RecordingFormatError, match="tf2_msgs/msg/TFMessage"):
        read_joint_states(out, "/tf_static")


def test_not_an_mcap_file(tmp_path: Path) -> None:
    """Files without the MCAP magic, and missing files, raise RecordingFormatError."""
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello, not mcap" * 10)
    for target in (bad, tmp_path / "missing.mcap"):
        for reader in (summary, read_metadata, read_joint_states):
            with pytest.raises(RecordingFormatError) as info:
                reader(target)
            assert str(target) in str(info.value)
            assert "\n" not in str(info.value)


def test_truncated_or_corrupt_files_raise_format_error(tmp_path: Path) -> None:
    """Truncated or byte-flipped recordings raise only one-line RecordingFormatErrors."""
    good = tmp_path / "good.mcap"
    _write_sample(good)
    data = good.read_bytes()
    rng = np.random.default_rng(5)
    cuts = sorted({8, 9, 20, 100, len(data) // 2, len(data) - 30, len(data) - 1})
    variants = [data[:cut] for cut in cuts]
    for position in rng.integers(8, len(data), 40).tolist():
        flipped = bytearray(data)
        flipped[position] ^= 0xFF
        variants.append(bytes(flipped))
    target = tmp_path / "bad.mcap"
    for variant in variants:
        target.write_bytes(variant)
        for reader in (summary, read_metadata, read_joint_states):
            try:
                reader(target)
            except RecordingFormatError as exc:
                assert "\n" not in str(exc)


def test_summary_has_statistics(tmp_path: Path) -> None:
    """summary() returns mcap's Summary with channels, schemas and statistics."""
    out = tmp_path / "take.mcap"
    stamps, _, _ = _write_sample(out)
    found = summary(out)
    assert found.statistics is not None
    assert found.statistics.message_start_time == stamps[0]
    assert {c.topic for c in found.channels.values()} >= {"/joint_states", "/markers"}
    assert mcapfile.PROFILE == "ros2"


def _rerun_has_mcap_check() -> bool:
    if shutil.which("rerun") is None:
        return False
    try:
        result = subprocess.run(
            ["rerun", "mcap", "--help"], capture_output=True, text=True, timeout=60, check=False
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return result.returncode == 0 and "check" in result.stdout


@pytest.mark.skipif(
    not _rerun_has_mcap_check(), reason="the installed rerun CLI has no 'rerun mcap check'"
)
def test_rerun_mcap_check_accepts_recording(tmp_path: Path) -> None:
    """'rerun mcap check --full' reports no issue for a written recording."""
    subprocess.run(["rerun", "analytics", "disable"], capture_output=True, timeout=60, check=False)
    out = tmp_path / "take.mcap"
    _write_sample(out)
    result = subprocess.run(
        ["rerun", "mcap", "check", "--full", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(out.read_bytes()[:-40])
    bad = subprocess.run(
        ["rerun", "mcap", "check", str(truncated)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert bad.returncode != 0
