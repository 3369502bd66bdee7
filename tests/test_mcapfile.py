"""Tests of the recording writer and reader helpers (labanrec.mcapfile, labanrec.ros2msg).

The last tests record a short take, checking the batch-written topics of labanrec.record.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import struct
import subprocess
import threading
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2._dynamic import serialize_dynamic

from labanrec.errors import InputError, OutputExistsError, RecordingFormatError
from labanrec.io import cdr, mcapfile, ros2msg
from labanrec.io.mcapfile import RecordingWriter, read_joint_states, read_metadata, summary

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
    """The ten top-level types labanrec writes all have a definition file."""
    assert set(ros2msg.available_types()) == {
        "sensor_msgs/msg/JointState",
        "std_msgs/msg/String",
        "tf2_msgs/msg/TFMessage",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/WrenchStamped",
        "geometry_msgs/msg/PoseArray",
        "visualization_msgs/msg/MarkerArray",
        "sensor_msgs/msg/PointCloud2",
        "rcl_interfaces/msg/Log",
        "trajectory_msgs/msg/JointTrajectory",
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


def test_a_long_recording_reaches_the_disk_as_it_is_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every SYNC_EVERY_BYTES written, the temporary file is flushed and synced to the disk
    (so the sync that finishes it waits only for its tail); the file reads back whole."""
    synced: list[int] = []
    real = mcapfile._fdatasync

    def recorded(fd: int) -> None:
        real(fd)
        synced.append(os.fstat(fd).st_size)

    monkeypatch.setattr(mcapfile, "SYNC_EVERY_BYTES", 20_000)
    monkeypatch.setattr(mcapfile, "_fdatasync", recorded)
    out = tmp_path / "take.mcap"
    rng = np.random.default_rng(0)
    names = [f"joint{k}" for k in range(7)]
    with RecordingWriter(out, chunk_size=8192) as writer:
        stamps = np.arange(3000, dtype=np.int64) * 1_000_000
        writer.write_joint_states("/joint_states", stamps, names, rng.normal(size=(3000, 7)))
        writer.flush()
        during = list(synced)
    assert len(during) >= 5, "no sync while recording"
    assert all(b - a >= 20_000 for a, b in zip([0, *during], during, strict=False))
    stamps_read, _ = read_joint_states(out)
    assert len(stamps_read) == 3000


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


def test_keyboard_interrupt_leaves_nothing_of_a_derived_file(tmp_path: Path) -> None:
    """A file made from another (an import, a recovery, a retime): Ctrl-C inside the with
    block leaves nothing, neither the output nor its temporary file (a recovery cut short
    had left a valid file of part of the log under the output's name)."""
    out = tmp_path / "recovered.mcap"
    stamps, position, _ = _joint_data(50)
    with pytest.raises(KeyboardInterrupt), RecordingWriter(out) as writer:
        writer.write_joint_states("/joint_states", stamps[:30], PANDA, position[:30])
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_keyboard_interrupt_keeps_a_valid_file(tmp_path: Path) -> None:
    """A take (``keep_if_interrupted``): Ctrl-C inside the with block finishes the file
    with what was written, then re-raises."""
    out = tmp_path / "take.mcap"
    stamps, position, _ = _joint_data(50)
    with pytest.raises(KeyboardInterrupt), RecordingWriter(out, keep_if_interrupted=True) as writer:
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


# --------------------------------------------------------------------------- batch writes


class _PlainWriter(Writer):
    """mcap's own Writer with RecordingWriter's settings: the per-message reference.

    mcap's Writer compresses each chunk with ``zstandard.compress`` at zstd's default level;
    the reference compresses at :data:`mcapfile.ZSTD_LEVEL`, as RecordingWriter does.
    """

    def __init__(self, output: Any, *, chunk_size: int) -> None:
        super().__init__(
            output,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
            enable_crcs=True,
            enable_data_crcs=True,
        )

    def _Writer__finalize_chunk(self) -> None:  # mcap's private name, compressed at our level
        import mcap.writer
        import zstandard

        real = mcap.writer.zstandard
        level = mcapfile.ZSTD_LEVEL
        mcap.writer.zstandard = _AtLevel(lambda data: zstandard.compress(data, level))
        try:
            super()._Writer__finalize_chunk()  # type: ignore[misc]
        finally:
            mcap.writer.zstandard = real

    def discard(self) -> None:
        """Nothing to stop (no worker thread)."""


class _AtLevel:
    """What mcap's Writer calls of zstandard (``compress``), at a given level."""

    def __init__(self, compress: Any) -> None:
        self.compress = compress


def _one_by_one(self: RecordingWriter, channel_id: int, log_times_ns: Any, payloads: Any) -> int:
    rows = cdr.split_rows(payloads) if isinstance(payloads, np.ndarray) else list(payloads)
    for stamp, data in zip(np.asarray(log_times_ns).tolist(), rows, strict=True):
        self._add(channel_id, stamp, data)
    return len(rows)


_STRING = serialize_dynamic("std_msgs/msg/String", ros2msg.message_definition("std_msgs/String"))[
    "std_msgs/msg/String"
]


def _write_batches(path: Path, chunk_size: int = 1 << 20) -> int:
    """A recording mixing every batch write with single writes; returns its message count."""
    rng = np.random.default_rng(7)
    links = ["panda_link0", "panda_link1", "panda_hand"]
    with RecordingWriter(path, chunk_size=chunk_size) as writer:
        writer.add_metadata("labanrec", {"take": 1})
        writer.write("/robot_description", "std_msgs/msg/String", {"data": "x" * 3000}, 0)
        writer.write_tf(
            "/tf_static", [0], ["world"], ["panda_link0"], np.zeros((1, 1, 3)),
            np.array([[[0.0, 0.0, 0.0, 1.0]]]), latched=True,
        )  # fmt: skip
        for block in range(8):
            n = int(rng.integers(0, 400))
            stamps = STAMP0_NS + block * 1_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
            q, dq, effort = rng.normal(size=(3, n, 7))
            writer.write_joint_states("/joint_states", stamps, PANDA, q, dq, effort)
            tf = stamps[::20]
            writer.write_tf(
                "/tf", tf, links[:2], links[1:], rng.normal(size=(len(tf), 2, 3)),
                rng.normal(size=(len(tf), 2, 4)),
            )  # fmt: skip
            hand = stamps[::10]
            writer.write_pose_stamped(
                "/virtual_hand/pose", hand[::-1], "panda_link0",  # log times out of order
                rng.normal(size=(len(hand), 3)), rng.normal(size=(len(hand), 4)),
            )  # fmt: skip
            writer.write_wrench_stamped(
                "/virtual_hand/wrench", hand, "", rng.normal(size=(len(hand), 3)),
                rng.normal(size=(len(hand), 3)),
            )  # fmt: skip
            writer.write("/status", "std_msgs/msg/String", {"data": "y" * block}, STAMP0_NS + block)
            status = writer.channel("/status", "std_msgs/msg/String")
            texts = [_STRING({"data": "z" * int(k)}) for k in rng.integers(0, 40, len(tf))]
            writer._add_many(status, tf, texts)  # payloads of different lengths
        writer.add_metadata("late", {"after": "the batches"})
        return writer.message_count


def _messages(path: Path, log_time_order: bool) -> list[tuple[str, int, int, int, bytes]]:
    with path.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        return [
            (channel.topic, m.log_time, m.publish_time, m.sequence, m.data)
            for _, channel, m in reader.iter_messages(log_time_order=log_time_order)
        ]


def _check_message_indexes(path: Path) -> int:
    """Check that every message index entry points at its message; return the entry count."""
    import zstandard
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader

    entries = 0
    chunk: bytes | None = None
    with path.open("rb") as stream:
        for record in StreamReader(stream, emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Chunk):
                chunk = zstandard.ZstdDecompressor().decompress(
                    record.data, max_output_size=record.uncompressed_size
                )
            elif isinstance(record, MessageIndex):
                assert chunk is not None
                for log_time, offset in record.records:
                    opcode, _, channel_id, _, logged = struct.unpack_from("<BQHIQ", chunk, offset)
                    assert (opcode, channel_id, logged) == (0x05, record.channel_id, log_time)
                    entries += 1
    return entries


@pytest.mark.parametrize("chunk_size", [1, 300, 4096, 65536, 1 << 20])
def test_batches_write_what_per_message_writes_would(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, chunk_size: int
) -> None:
    """Batch writes give mcap's per-message file: same messages, indexes, chunks, statistics."""
    batched, reference = tmp_path / "batched.mcap", tmp_path / "reference.mcap"
    count = _write_batches(batched, chunk_size)
    with monkeypatch.context() as patch:
        patch.setattr(mcapfile, "_BulkWriter", _PlainWriter)
        patch.setattr(RecordingWriter, "_add_many", _one_by_one)
        assert _write_batches(reference, chunk_size) == count
    assert len(_messages(batched, False)) == count
    assert _check_message_indexes(batched) == count
    if batched.read_bytes() != reference.read_bytes():  # the same bytes hold all below
        for order in (False, True):
            assert _messages(batched, order) == _messages(reference, order)
        ours, theirs = summary(batched), summary(reference)
        assert ours.statistics == theirs.statistics  # counts per channel, start and end times
        assert ours.chunk_indexes == theirs.chunk_indexes
        pytest.fail("the same messages, statistics and chunk indexes, but other bytes")


def _mcap_bytes(writer_class: type[Writer], chunk_size: int, batched: bool) -> bytes:
    """Twelve 40-byte messages on two channels, written in batches of 5 or one by one."""
    import io

    stream = io.BytesIO()
    writer = writer_class(stream, chunk_size=chunk_size)
    writer.start(profile="ros2", library="test")
    schema = writer.register_schema(name="s", encoding="ros2msg", data=b"x")
    channels = [writer.register_channel(f"/c{k}", "cdr", schema) for k in range(2)]
    payloads = np.arange(12 * 9, dtype=np.uint8).reshape(12, 9)
    times = np.arange(12, dtype=np.uint64) * 7 + 3
    for start in range(0, 12, 5):
        rows = slice(start, start + 5)
        channel = channels[start // 5 % 2]
        if batched:
            sequences = np.arange(12, dtype=np.uint32)[rows]
            writer.add_messages(channel, times[rows], sequences, payloads[rows])  # type: ignore[attr-defined]
        else:
            for k in range(start, min(start + 5, 12)):
                writer.add_message(channel, int(times[k]), bytes(payloads[k]), int(times[k]), k)
    writer.finish()  # type: ignore[no-untyped-call]
    return stream.getvalue()


def test_chunks_close_after_the_same_message_as_mcaps() -> None:
    """For every chunk size around the message boundaries, batches close chunks where mcap does."""
    for chunk_size in range(1, 700):
        batched = _mcap_bytes(mcapfile._BulkWriter, chunk_size, batched=True)
        assert batched == _mcap_bytes(_PlainWriter, chunk_size, batched=False), chunk_size


def test_batches_continue_sequences_and_counts(tmp_path: Path) -> None:
    """Sequence numbers run on across single and batch writes of a topic; counts add up."""
    out = tmp_path / "take.mcap"
    with RecordingWriter(out) as writer:
        writer.write("/pose", "geometry_msgs/msg/PoseStamped", {}, 5)
        n = writer.write_pose_stamped(
            "/pose", [6, 7, 8], "base", np.zeros((3, 3)), np.zeros((3, 4))
        )
        assert n == 3 and writer.message_count == 4
        assert writer.write_wrench_stamped("/w", [], "", np.zeros((0, 3)), np.zeros((0, 3))) == 0
        writer.write("/pose", "geometry_msgs/msg/PoseStamped", {}, 9)
    items = _messages(out, False)
    assert [(topic, t, seq) for topic, t, _, seq, _ in items] == [
        ("/pose", t, t - 5) for t in range(5, 10)
    ]
    found = summary(out)
    assert found.statistics is not None
    assert found.statistics.message_count == 5
    assert {c.topic for c in found.channels.values()} == {"/pose", "/w"}


@pytest.mark.parametrize(
    "log_times", [np.array([1, -2]), np.array([1.0, 2.0]), np.array([1, 2, 3]), np.zeros((2, 1))]
)
def test_batch_log_times_are_checked(tmp_path: Path, log_times: np.ndarray) -> None:
    """Negative, non-integer or wrongly shaped batch log times raise InputError."""
    with RecordingWriter(tmp_path / "take.mcap") as writer:
        channel = writer.channel("/status", "std_msgs/msg/String")
        with pytest.raises(InputError, match="log_times_ns"):
            writer._add_many(channel, log_times, [_STRING({"data": "a"})] * 2)
        assert writer.message_count == 0


def test_batch_topic_type_conflict_is_refused(tmp_path: Path) -> None:
    """A batch write to a topic registered with another type raises InputError."""
    with RecordingWriter(tmp_path / "take.mcap") as writer:
        writer.channel("/tf", "std_msgs/msg/String")
        with pytest.raises(InputError, match="already registered"):
            writer.write_tf("/tf", [0], ["a"], ["b"], np.zeros((1, 1, 3)), np.zeros((1, 1, 4)))


@pytest.mark.parametrize("break_mcap", ["method", "state"])
def test_unknown_mcap_internals_fail_loudly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, break_mcap: str
) -> None:
    """An mcap Writer without the internals used raises a clear RuntimeError and leaves no file."""
    if break_mcap == "method":
        monkeypatch.delattr(Writer, "_Writer__finalize_chunk")
    else:
        original = Writer.__init__

        def without_chunk_indexes(self: Writer, *args: Any, **kwargs: Any) -> None:
            original(self, *args, **kwargs)
            del self._Writer__chunk_indices  # type: ignore[attr-defined]

        monkeypatch.setattr(Writer, "__init__", without_chunk_indexes)
    with pytest.raises(RuntimeError, match=r"mcap>=1\.6,<1\.7") as info:
        RecordingWriter(tmp_path / "take.mcap")
    assert "_Writer__" in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_write_error_in_the_chunk_thread_aborts_cleanly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A failed chunk write (disk full) surfaces as InputError; no file or thread is left."""

    def disk_full(self: Any, data: bytes) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(mcapfile._BulkWriter, "_emit", disk_full)
    stamps, position, _ = _joint_data(6)
    writer = RecordingWriter(tmp_path / "take.mcap", chunk_size=1000)
    writer.write_joint_states("/joint_states", stamps, PANDA, position)  # closes a chunk
    with pytest.raises(InputError, match="No space left on device"):
        writer.finish()
    assert list(tmp_path.iterdir()) == []
    assert not [t for t in threading.enumerate() if t.name.startswith("labanrec-mcap")]


def test_abort_stops_the_chunk_thread(tmp_path: Path) -> None:
    """Aborting with chunks queued leaves neither a file nor the worker thread."""
    stamps, position, _ = _joint_data(300)
    writer = RecordingWriter(tmp_path / "take.mcap", chunk_size=2000)
    writer.write_joint_states("/joint_states", stamps, PANDA, position)
    writer.abort()
    assert list(tmp_path.iterdir()) == []
    assert not [t for t in threading.enumerate() if t.name.startswith("labanrec-mcap")]


def test_rosbags_reads_batched_topics(tmp_path: Path) -> None:
    """rosbags deserialises batch-written TFMessage, PoseStamped and WrenchStamped values."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / "take.mcap"
    stamps = STAMP0_NS + np.arange(4, dtype=np.int64) * 10_000_000
    translation = np.arange(24, dtype=float).reshape(4, 2, 3)
    rotation = np.tile([0.0, 0.0, 0.6, 0.8], (4, 2, 1))
    with RecordingWriter(out) as writer:
        writer.write_tf("/tf", stamps, ["panda_link0", "panda_link1"],
                        ["panda_link1", "panda_link2"], translation, rotation)  # fmt: skip
        writer.write_pose_stamped("/pose", stamps, "panda_link0", translation[:, 0], rotation[:, 0])
        writer.write_wrench_stamped("/wrench", stamps, "", translation[:, 1], -translation[:, 0])
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        decoded: dict[str, list[tuple[int, Any]]] = {}
        for connection, timestamp, raw in reader.messages():
            decoded.setdefault(connection.topic, []).append(
                (timestamp, reader.deserialize(raw, connection.msgtype))
            )
    assert [t for t, _ in decoded["/tf"]] == stamps.tolist()
    last = decoded["/tf"][3][1].transforms[1]
    assert (last.header.frame_id, last.child_frame_id) == ("panda_link1", "panda_link2")
    assert last.header.stamp.sec * 10**9 + last.header.stamp.nanosec == stamps[3]
    assert (last.transform.translation.z, last.transform.rotation.w) == (23.0, 0.8)
    pose = decoded["/pose"][2][1]
    assert (pose.header.frame_id, pose.pose.position.y, pose.pose.orientation.z) == (
        "panda_link0", 13.0, 0.6,
    )  # fmt: skip
    wrench = decoded["/wrench"][1][1].wrench
    assert (wrench.force.x, wrench.torque.z) == (9.0, -8.0)


@pytest.mark.skipif(
    not _rerun_has_mcap_check(), reason="the installed rerun CLI has no 'rerun mcap check'"
)
def test_rerun_mcap_check_accepts_batched_recording(tmp_path: Path) -> None:
    """'rerun mcap check --full' reports no issue for a file of batch writes and small chunks."""
    subprocess.run(["rerun", "analytics", "disable"], capture_output=True, timeout=60, check=False)
    out = tmp_path / "take.mcap"
    _write_batches(out, chunk_size=4096)
    result = subprocess.run(
        ["rerun", "mcap", "check", "--full", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr


# --------------------------------------------------------------------------- recording


def test_recorded_take_has_batched_topics_at_their_rates(tmp_path: Path) -> None:
    """labanrec.record writes /tf at 50 Hz, the hand at 100 Hz, stamps equal to log times."""
    import labanrec
    from labanrec.robot.transforms import link_transforms, urdf_joints

    out = tmp_path / "angry.mcap"
    result = labanrec.record(labanrec.RecordConfig(labanrec.get_expression("angry"), out))
    moving = tuple(j for j in urdf_joints() if not j.is_fixed)
    log_times, joints = read_joint_states(out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages

        by_topic: dict[str, list[Any]] = {}
        topics = ["/tf", "/virtual_hand/pose", "/virtual_hand/wrench"]  # not the 1 kHz joints
        for item in read_ros2_messages(str(out), topics=topics):
            by_topic.setdefault(item.channel.topic, []).append(item)
    duration_s = result.duration_s
    assert abs(len(by_topic["/tf"]) - 50 * duration_s) <= 2
    assert len(by_topic["/virtual_hand/pose"]) == len(by_topic["/virtual_hand/wrench"])
    assert abs(len(by_topic["/virtual_hand/pose"]) - 100 * duration_s) <= 2
    for topic in ("/virtual_hand/pose", "/virtual_hand/wrench"):
        for item in by_topic[topic]:
            stamp = item.ros_msg.header.stamp
            assert stamp.sec * 10**9 + stamp.nanosec == item.log_time_ns
            assert item.ros_msg.header.frame_id == "panda_link0"
    pose = by_topic["/virtual_hand/pose"][5].ros_msg.pose.orientation
    assert (pose.x, pose.y, pose.z, pose.w) == (0.0, 0.0, 0.0, 1.0)
    torque = by_topic["/virtual_hand/wrench"][5].ros_msg.wrench.torque
    assert (torque.x, torque.y, torque.z) == (0.0, 0.0, 0.0)
    row = {int(t): k for k, t in enumerate(log_times.tolist())}
    tf = [item for item in by_topic["/tf"] if item.log_time_ns in row][1:40]
    q = joints.position[[row[item.log_time_ns] for item in tf]]
    translation, rotation = link_transforms(q, moving)
    for k, item in enumerate(tf):
        transforms = item.ros_msg.transforms
        assert [(t.header.frame_id, t.child_frame_id) for t in transforms] == [
            (j.parent, j.child) for j in moving
        ]
        for j, t in enumerate(transforms):
            stamp = t.header.stamp
            assert stamp.sec * 10**9 + stamp.nanosec == item.log_time_ns
            got = np.array([t.transform.translation.x, t.transform.translation.y,
                            t.transform.translation.z])  # fmt: skip
            np.testing.assert_allclose(got, translation[k, j], atol=1e-12)
            r = t.transform.rotation
            quaternion = np.array([r.x, r.y, r.z, r.w])
            same = min(np.abs(quaternion - rotation[k, j]).max(),
                       np.abs(quaternion + rotation[k, j]).max())  # fmt: skip
            assert same < 1e-12  # the same rotation (q and -q)


def test_block_writer_transforms_match_pinocchio() -> None:
    """The recorder's vectorised /tf transforms equal link_transforms (quaternions up to sign)."""
    from labanrec.io.blocks import BlockWriter
    from labanrec.robot.transforms import link_transforms, urdf_joints

    block_writer = BlockWriter(None, 1000, 1e-3)  # type: ignore[arg-type]
    assert block_writer.moving == tuple(j for j in urdf_joints() if not j.is_fixed)
    assert block_writer._kinematics is not None  # the fast path is in use
    rng = np.random.default_rng(4)
    q = rng.uniform(-3.0, 3.0, size=(500, 9))
    q[:, 7:] = rng.uniform(0.0, 0.04, size=(500, 2))
    translation, rotation = block_writer._moving_transforms(q)
    expected_t, expected_r = link_transforms(q, block_writer.moving)
    np.testing.assert_allclose(translation, expected_t, rtol=0, atol=1e-12)
    sign = np.where(np.sum(rotation * expected_r, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(rotation * sign, expected_r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rotation, axis=-1), 1.0, atol=1e-12)


def test_an_output_that_is_no_regular_file_is_refused_even_with_force(tmp_path: Path) -> None:
    """A FIFO (or a device) at the output path is not replaced by a file with --force (a
    run against /dev/null had replaced it); nothing is written."""
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):
        RecordingWriter(fifo, force=True)
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.mcap"]


def test_the_study_plot_and_render_outputs_are_never_written_through_a_fifo(
    tmp_path: Path,
) -> None:
    """study simulate, plot and render (its videos and its order sheet) had replaced a FIFO
    or a device node at their output by a regular file with --force (a run as root had
    replaced /dev/full); they refuse it as every other output does."""
    from labanrec.study.simulate import SimulationConfig, simulate
    from labanrec.viz.plot import plot
    from labanrec.viz.render import RenderOptions, render, render_survey

    from .conftest import RECORDINGS

    cases = {
        "answers.csv": lambda p: simulate(SimulationConfig(), p, force=True),
        "figure.png": lambda p: plot([RECORDINGS / "shy.mcap"], p, force=True),
        "video.mp4": lambda p: render([RECORDINGS / "shy.mcap"], p, RenderOptions(), force=True),
    }
    shy, look = [RECORDINGS / "shy.mcap"], RenderOptions()
    cases["sv-order.csv"] = lambda p: render_survey(shy, p.with_name("sv.mp4"), 1, look, force=True)
    for name, write in cases.items():
        fifo = tmp_path / name
        os.mkfifo(fifo)
        with pytest.raises(InputError, match="not a regular file"):
            write(fifo)
        assert stat.S_ISFIFO(fifo.lstat().st_mode), name


def test_an_interrupt_while_a_file_is_finished_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C landing in the summary's write or its fsync had left the temporary file behind
    (1 interrupt in 10-25 of annotate and demo)."""
    out = tmp_path / "out.mcap"
    writer = RecordingWriter(out)
    writer.write_joint_states("/joint_states", np.array([1, 2], dtype=np.int64),
                              ("a",), np.zeros((2, 1)))  # fmt: skip

    def interrupted(fd: int) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        writer.finish()
    assert list(tmp_path.iterdir()) == []
