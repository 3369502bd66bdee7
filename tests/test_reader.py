"""The one JointState reader (issue 11, item 3): damaged chunks are an error, never wrong
data; out-of-order messages are sorted the same way by every entry point; files without
indexes read the same through mcap's reader."""

from __future__ import annotations

import functools
import shutil
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from labanrec.cli import main
from labanrec.errors import LabanrecError, RecordingFormatError
from labanrec.io.mcapfile import read_joint_states
from labanrec.io.recording import read_recording
from labanrec.io.trajectory import JointTrajectory, load_trajectory
from tests.conftest import RECORDINGS
from tests.imperfect_logs import write_log

SOURCE = RECORDINGS / "angry.mcap"
"""The shortest shipped recording (14 chunks): a read that finds no damage reads all of it."""
FLIPS = 200
EARLY_CHUNKS = 4
SEED = 20261215
READERS: dict[str, Callable[[Path], JointTrajectory]] = {
    "load_trajectory": load_trajectory,
    "read_recording": lambda path: read_recording(path).trajectory,
}


def _same(a: JointTrajectory, b: JointTrajectory) -> bool:
    return (
        a.t0_ns == b.t0_ns
        and np.array_equal(a.time_s, b.time_s)
        and np.array_equal(a.q_rad, b.q_rad)
        and np.array_equal(a.finger_m, b.finger_m)
        and a.joint_names == b.joint_names
    )


def _chunk_spans(path: Path) -> list[tuple[int, int]]:
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return [
        (c.chunk_start_offset, c.chunk_start_offset + c.chunk_length) for c in summary.chunk_indexes
    ]


def test_bit_flips_inside_chunks_are_an_error_or_the_original_data(tmp_path: Path) -> None:
    """A flipped bit anywhere in a chunk record: a one-line error, or exactly the original."""
    original = SOURCE.read_bytes()
    expected = load_trajectory(SOURCE)
    spans = sorted(_chunk_spans(SOURCE))
    rng = np.random.default_rng(SEED)
    # FLIPS positions in the first EARLY_CHUNKS chunks (a read that fails there stops
    # early, which keeps the test fast), and two in every later chunk.
    early = np.concatenate([np.arange(a, b) for a, b in spans[:EARLY_CHUNKS]])
    later = [rng.integers(a, b, size=2) for a, b in spans[EARLY_CHUNKS:]]
    positions = np.concatenate([rng.choice(early, size=FLIPS, replace=False), *later])
    bits = rng.integers(0, 8, size=len(positions))
    target = tmp_path / "flipped.mcap"
    outcomes = {"error": 0, "original": 0}
    assert len(spans) > EARLY_CHUNKS
    for position, bit in zip(positions.tolist(), bits.tolist(), strict=True):
        damaged = bytearray(original)
        damaged[position] ^= 1 << bit
        target.write_bytes(damaged)
        for name, reader in READERS.items():
            try:
                got = reader(target)
            except LabanrecError as exc:
                text = str(exc)
                assert "\n" not in text and text.startswith(str(target)), (position, name, text)
                outcomes["error"] += 1
                continue
            assert _same(got, expected), f"{name}: wrong data after a flip at byte {position}"
            outcomes["original"] += 1
    assert SOURCE.read_bytes() == original
    assert outcomes["error"] > FLIPS, outcomes  # most flips land in compressed data


def test_a_chunk_crc_mismatch_names_the_chunk(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A chunk whose stored CRC is wrong: exit 2, one line naming the file and the chunk."""
    start = min(a for a, _ in _chunk_spans(SOURCE))
    target = tmp_path / "crc.mcap"
    shutil.copyfile(SOURCE, target)
    damaged = bytearray(target.read_bytes())
    crc_at = start + 9 + 8 + 8 + 8  # opcode, length, start and end times, uncompressed size
    damaged[crc_at] ^= 0x01
    target.write_bytes(damaged)
    with pytest.raises(RecordingFormatError, match=f"chunk at byte {start} fails its CRC"):
        load_trajectory(target)
    with pytest.raises(RecordingFormatError, match=f"chunk at byte {start} fails its CRC"):
        read_joint_states(target)
    # The stages name the chunk too, not the data section its header's CRC lies in.
    for command in (["info", str(target)], ["annotate", str(target), "--no-write"]):
        assert main(command) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"labanrec: error: {target}: chunk at byte {start}"), err
        assert len(err.splitlines()) == 1


@functools.cache
def _source() -> tuple[Any, Any, tuple[Any, ...]]:
    """The schema, channel and messages of the source's /joint_states, read by mcap."""
    with open(SOURCE, "rb") as stream:
        items = list(make_reader(stream).iter_messages(topics=["/joint_states"]))
    return items[0][0], items[0][1], tuple(m for _, _, m in items)


def _messages(count: int) -> list[Any]:
    """The first ``count`` /joint_states messages of the source."""
    return list(_source()[2][:count])


def _write(
    path: Path,
    messages: list[Any],
    *,
    indexed: bool = True,
    chunked: bool = True,
    log_times: list[int] | None = None,
) -> None:
    schema, channel, _ = _source()
    with open(path, "wb") as stream:
        writer = Writer(
            stream,
            chunk_size=16 * 1024,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL if indexed else IndexType.NONE,
            use_chunking=chunked,
        )
        writer.start(profile="ros2", library="labanrec tests")
        sid = writer.register_schema(schema.name, schema.encoding, schema.data)
        cid = writer.register_channel(
            channel.topic, channel.message_encoding, sid, channel.metadata
        )
        for k, message in enumerate(messages):
            log_time = message.log_time if log_times is None else log_times[k]
            writer.add_message(cid, log_time, message.data, log_time, sequence=k)
        writer.finish()


def test_out_of_order_messages_are_sorted_by_every_entry_point(tmp_path: Path) -> None:
    """Shuffled messages (across and within chunks) come back in log-time order, the same
    through load_trajectory, read_recording and read_joint_states, indexed or not."""
    messages = _messages(3000)
    in_order = tmp_path / "in-order.mcap"
    _write(in_order, messages)
    expected = load_trajectory(in_order)
    expected_times, expected_batch = read_joint_states(in_order)
    order = np.random.default_rng(SEED).permutation(len(messages))
    shuffled = [messages[i] for i in order.tolist()]
    for indexed in (True, False):
        path = tmp_path / f"shuffled-{indexed}.mcap"
        _write(path, shuffled, indexed=indexed)
        for name, reader in READERS.items():
            assert _same(reader(path), expected), (name, indexed)
        times, batch = read_joint_states(path)
        assert np.array_equal(times, expected_times)
        assert np.array_equal(batch.position, expected_batch.position)
        assert np.array_equal(batch.stamps_ns, expected_batch.stamps_ns)


def test_equal_log_times_keep_file_order(tmp_path: Path) -> None:
    """The sort is stable: messages sharing a log time stay in file order, on both paths."""
    messages = _messages(400)
    log_times = [int(m.log_time) for m in messages]
    swapped = log_times[200:] + log_times[:200]  # out of order, every time twice but one
    swapped[10] = swapped[11]
    for indexed in (True, False):
        path = tmp_path / f"ties-{indexed}.mcap"
        _write(path, messages, indexed=indexed, log_times=swapped)
        times, batch = read_joint_states(path)
        order = np.argsort(np.array(swapped), kind="stable")
        assert np.array_equal(times, np.array(swapped)[order])
        stamps = np.array([m.log_time for m in messages])[order]
        assert np.array_equal(batch.stamps_ns, stamps)  # header stamps = original log times
        # The header stamps jump back once (the rotation), the arm's positions with them:
        # messages logged in another order, not a clock's jump, so the log times, which
        # repeat, are taken and refused.
        with pytest.raises(LabanrecError, match="repeats"):
            load_trajectory(path)


@pytest.mark.parametrize("chunked", [True, False])
def test_a_file_without_indexes_reads_the_same(tmp_path: Path, chunked: bool) -> None:
    """Without chunk and message indexes, mcap's reader (CRCs checked) gives the same data."""
    messages = _messages(2000)
    indexed = tmp_path / "indexed.mcap"
    plain = tmp_path / "plain.mcap"
    _write(indexed, messages)
    _write(plain, messages, indexed=False, chunked=chunked)
    with open(plain, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and not summary.chunk_indexes
    expected = load_trajectory(indexed)
    for name, reader in READERS.items():
        assert _same(reader(plain), expected), name
    times, batch = read_joint_states(plain)
    expected_times, expected_batch = read_joint_states(indexed)
    assert np.array_equal(times, expected_times)
    assert np.array_equal(batch.position, expected_batch.position)


def test_a_damaged_chunk_without_indexes_is_an_error(tmp_path: Path) -> None:
    """On the fallback path too, a chunk whose CRC fails is a one-line error."""
    messages = _messages(2000)
    plain = tmp_path / "plain.mcap"
    _write(plain, messages, indexed=False)
    data = bytearray(plain.read_bytes())
    (header_length,) = struct.unpack_from("<Q", data, 8 + 1)
    first_chunk = 8 + 9 + header_length  # after the magic and the header record
    (length,) = struct.unpack_from("<Q", data, first_chunk + 1)
    assert data[first_chunk] == 0x06 and length > 1000
    crc_at = first_chunk + 9 + 24
    data[crc_at] ^= 0x80
    plain.write_bytes(data)
    with pytest.raises(RecordingFormatError) as info:
        load_trajectory(plain)
    assert "\n" not in str(info.value) and str(plain) in str(info.value)
    assert "crc validation failed in Chunk" in str(info.value)
    assert "record ending at byte" in str(info.value)


def _joint_index_entries(path: Path) -> int:
    """Byte offset of the first (log time, offset) entry of the first chunk's
    /joint_states message index."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    channel = next(c for c in summary.channels.values() if c.topic == "/joint_states")
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    return first.message_index_offsets[channel.id] + 9 + 2 + 4  # opcode, length, id, count


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("same offset twice", "two index entries at one message"),
        ("log time off by one", "disagrees with the message's log time"),
        ("offset past the chunk", "points outside it"),
        ("offset into a message", "not a message"),
    ],
)
def test_message_indexes_that_disagree_with_the_chunk_are_errors(
    tmp_path: Path, edit: str, message: str
) -> None:
    """Message index entries are checked against the chunk they point into."""
    target = tmp_path / "index.mcap"
    shutil.copyfile(SOURCE, target)
    data = bytearray(target.read_bytes())
    entries = _joint_index_entries(target)
    time0, offset0, _time1, offset1 = struct.unpack_from("<QQQQ", data, entries)
    if edit == "same offset twice":
        struct.pack_into("<Q", data, entries + 24, offset0)
    elif edit == "log time off by one":
        struct.pack_into("<Q", data, entries, time0 + 1)
    elif edit == "offset past the chunk":
        struct.pack_into("<Q", data, entries + 8, 1 << 40)
    else:
        struct.pack_into("<Q", data, entries + 8, offset0 + 3)
    assert offset1 > offset0
    target.write_bytes(data)
    for reader in (load_trajectory, read_joint_states):
        with pytest.raises(RecordingFormatError, match=message) as info:
            reader(target)
        assert "\n" not in str(info.value) and str(target) in str(info.value)


def _data_end_at(data: bytes) -> int:
    """The offset of the DataEnd record: just before the summary (the footer's
    summary_start), its opcode 0x0F."""
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)[0]
    assert data[summary_start - 13] == 0x0F
    return int(summary_start) - 13


def _without_data_crc(data: bytes) -> bytes:
    """``data`` with its data section CRC zeroed (no CRC stored, as the MCAP spec allows)."""
    out = bytearray(data)
    struct.pack_into("<I", out, _data_end_at(data) + 9, 0)
    return bytes(out)


def test_a_changed_metadata_value_is_refused_by_the_data_section_crc(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One digit of a waypoint in the session record changed (line A's end at x 0.6 ->
    0.9 m): the metadata lies outside the chunks, whose CRCs were the only ones checked, so
    annotate read the changed waypoint as the take's own and exited 0. Now every stage
    refuses the file by its data section's CRC (exit 2, one line), doctor names that one
    problem (it had said "unreadable record" and "the file was not finished"), and recover
    keeps the messages but says the record it copied may have changed (exit 1)."""
    data = SOURCE.read_bytes()
    at = data.index(b'"end_m":[0.6,', data.index(b"labanrec.session"))
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(data[:at] + b'"end_m":[0.9,' + data[at + 13 :])
    with pytest.raises(RecordingFormatError, match=r"the data section is damaged"):
        read_recording(damaged)
    retimed = str(tmp_path / "r.mcap")
    for command in (["annotate", str(damaged), "--no-write"], ["info", str(damaged)],
                    ["retime", str(damaged), "--time", "sustained", "-o", retimed],
                    ["view", str(damaged), "--save", str(tmp_path / "v.rrd")]):  # fmt: skip
        assert main(command) == 2, command
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(damaged) in err, err
        assert "the data section is damaged" in err, err
    assert not (tmp_path / "r.mcap").exists() and not (tmp_path / "v.rrd").exists()
    from labanrec.io.doctor import doctor
    from labanrec.io.recover import recover

    report = doctor(damaged)
    assert len(report.problems) == 1 and "data section is damaged" in report.problems[0]
    assert doctor(SOURCE).clean
    recovered = recover(damaged, tmp_path / "recovered.mcap")
    assert not recovered.complete and "copied as it is" in recovered.damaged[0]
    assert main(["recover", str(damaged), "-o", str(tmp_path / "again.mcap")]) == 1
    # The same change with no CRC stored is not caught by a CRC (the stages read it).
    unchecked = tmp_path / "unchecked.mcap"
    unchecked.write_bytes(_without_data_crc(damaged.read_bytes()))
    assert read_recording(unchecked).waypoints_m is not None


def test_a_damaged_summary_is_refused_by_its_crc(tmp_path: Path) -> None:
    """A bit flipped in the summary section (its indexes, statistics, channels): the stages
    take the channels and chunk indexes from it, so they refuse it by the footer's summary
    CRC, as doctor reports it."""
    data = bytearray(SOURCE.read_bytes())
    summary_start = _data_end_at(bytes(data)) + 13
    data[summary_start + 100] ^= 0x04
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    with pytest.raises(RecordingFormatError, match=r"the summary section is damaged"):
        read_recording(damaged)


@pytest.mark.parametrize(("key", "flipped"), [(b"expression", b"uxpression"),
                                              (b'"effort"', b'"eff/rt"')])  # fmt: skip
def test_a_damaged_metadata_key_is_refused_not_ignored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], key: bytes, flipped: bytes
) -> None:
    """A flipped bit in a key of the session record (top level, or inside the expression)
    is a damaged file: every stage refuses it naming the record and the key (exit 2).
    Annotate had found no expression there, checked nothing and exited 0. The file's data
    section CRC is zeroed, as a writer that stores none (rosbag2's) leaves it, so that the
    keys' own check is what refuses it (with the CRC, the CRC does first)."""
    data = SOURCE.read_bytes()
    start = data.index(b"labanrec.session")
    at = data.index(key, start)
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(_without_data_crc(data[:at] + flipped + data[at + len(key) :]))
    with pytest.raises(RecordingFormatError, match=r"labanrec\.session metadata is damaged"):
        read_recording(damaged)
    assert main(["annotate", str(damaged), "--no-write"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(damaged) in err
    assert "the key" in err and ("is missing" in err or "unknown key" in err)


def test_info_says_the_duration_the_stages_read_when_the_stamps_disagree(tmp_path: Path) -> None:
    """Header stamps at twice the log times (as ``ros2 bag record`` writes them): the
    stages time the joints by the stamps (15 s), and info, which gave only the log time's
    7.6 s, now says both."""
    from labanrec.io.info import format_info, recording_info

    log_ns, batch = read_joint_states(SOURCE)
    log_s = (log_ns[::10] - log_ns[0]) / 1e9
    path = write_log(tmp_path / "stamps.mcap", 2 * log_s, batch.position[::10, :7], log_s)
    staged = read_recording(path).trajectory.time_s
    info = recording_info(path)
    assert info.joints_clock == "header.stamp"
    assert info.joints_duration_s == pytest.approx(float(staged[-1] - staged[0]), abs=1e-9)
    assert info.joints_duration_s == pytest.approx(2 * info.duration_s, rel=1e-6)
    assert f"Joints' duration:  {info.joints_duration_s:.3f} s by header.stamp" in format_info(info)
    plain = recording_info(SOURCE)  # stamps and log times agree: no second line
    assert "Joints' duration" not in format_info(plain)


def test_info_says_when_the_description_is_another_arms(tmp_path: Path) -> None:
    """A file with the Panda's joints under the FR3's /robot_description: info says the
    stages need --robot panda (it printed the FR3 as the file's arm, and no limits beside
    the joints, unsaid), as the stages do; a file whose description is its joints' arm
    has no note."""
    from labanrec.errors import InputError
    from labanrec.io import mcapfile
    from labanrec.io.info import format_info, recording_info
    from labanrec.robot.arms import builtin_arm

    _, batch = mcapfile.read_joint_states(RECORDINGS / "shy.mcap")
    mixed = tmp_path / "mixed.mcap"
    with mcapfile.RecordingWriter(mixed) as writer:
        writer.write("/robot_description", "std_msgs/msg/String",
                     {"data": builtin_arm("fr3").urdf_text}, 0)  # fmt: skip
        writer.write_joint_states("/joint_states", batch.stamps_ns, batch.names, batch.position)
    info = recording_info(mixed)
    assert info.arm is not None and info.arm.name == "fr3"
    assert "its joints are the panda's, its /robot_description the fr3's" in info.arm_note
    assert "--robot panda" in format_info(info)
    with pytest.raises(InputError, match="give --robot panda"):
        read_recording(mixed)
    assert recording_info(RECORDINGS / "shy.mcap").arm_note == ""


def test_a_description_read_as_a_builtin_arm_must_be_that_arm(tmp_path: Path) -> None:
    """A /robot_description whose meshes are not installed here (a real bag's) is read as
    the built-in arm its joint names name only where its chain is that arm's: the Panda's
    own URDF with franka_description's mesh paths reads as the Panda, but one whose
    joint 4 sits 5 cm further out is refused, naming --robot (it was read as the Panda,
    unsaid: its joints measured on another arm's chain)."""
    import xml.etree.ElementTree as ET

    from labanrec.errors import InputError
    from labanrec.io import mcapfile
    from labanrec.robot.arms import builtin_arm

    panda = builtin_arm("panda")
    _, batch = mcapfile.read_joint_states(RECORDINGS / "shy.mcap")
    text = panda.urdf_text.replace("package://example-robot-data/robots/panda_description",
                                   "package://franka_description")  # fmt: skip
    root = ET.fromstring(text)
    for joint in root.findall("joint"):
        if joint.get("name") == "panda_joint4":
            origin = joint.find("origin")
            assert origin is not None
            x, y, z = (float(v) for v in origin.get("xyz", "0 0 0").split())
            origin.set("xyz", f"{x + 0.05} {y} {z}")
    longer = ET.tostring(root, encoding="unicode")
    for name, description in (("real", text), ("longer", longer)):
        path = tmp_path / f"{name}.mcap"
        with mcapfile.RecordingWriter(path) as writer:
            writer.write("/robot_description", "std_msgs/msg/String", {"data": description}, 0)
            writer.write_joint_states("/joint_states", batch.stamps_ns, batch.names,
                                      batch.position)  # fmt: skip
    assert read_recording(tmp_path / "real.mcap").arm.name == "panda"
    with pytest.raises(InputError, match=r"not the panda \(panda_joint4 sits 50.0 mm .*--robot"):
        read_recording(tmp_path / "longer.mcap")


def test_info_refuses_a_topic_the_file_lacks_and_names_joints_of_another_arm(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``info --topic /joint_state`` (a typo) is exit 2 naming the file's JointState
    topics (it had printed the rest, without joints, exit 0); ``info --robot xarm7`` of a
    Panda take says its joints are not the xArm's (it printed the xArm, unsaid)."""
    shy = str(RECORDINGS / "shy.mcap")
    assert main(["info", shy, "--topic", "/joint_state"]) == 2
    assert "no topic /joint_state (its JointState topics: /joint_states)" in capsys.readouterr().err
    assert main(["info", shy, "--robot", "xarm7"]) == 0
    assert "its joints are not the xarm7's, they are the panda's" in capsys.readouterr().out


def test_info_names_a_users_urdf_that_calls_its_robot_panda(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A user's URDF whose <robot name> is "panda" and whose joints are renamed: info of a
    Panda take read with it says the joints are the built-in Panda's, not that URDF's (it
    had said "not the panda's, they are the panda's")."""
    from labanrec.robot.arms import builtin_arm

    urdf = tmp_path / "renamed.urdf"
    urdf.write_text(builtin_arm("panda").urdf_text.replace("panda_joint", "my_joint"))
    assert main(["info", str(RECORDINGS / "shy.mcap"), "--robot", str(urdf)]) == 0
    out = capsys.readouterr().out
    assert "its joints are the built-in panda's, not those of renamed.urdf" in out, out
