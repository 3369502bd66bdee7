"""The JointState reader decodes each chunk in place (issue 11, item 3): on a file whose
chunks mix JointState messages of several encodings and lengths with other channels' records,
every entry point returns bit for bit what mcap's own reader and mcap_ros2's decoder give."""

from __future__ import annotations

import functools
import io
import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2._cdr import CdrWriter, EncapsulationKind
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from labanrec.io import cdr
from labanrec.io.channel_reader import iter_joint_states
from labanrec.io.mcapfile import read_joint_states
from labanrec.io.recording import read_recording
from labanrec.io.ros2msg import message_definition
from labanrec.io.trajectory import load_trajectory
from labanrec.robot.arms import builtin_arm

TYPE = cdr.TYPE_NAME
STRING = "std_msgs/msg/String"
PANDA = builtin_arm("panda")
NAMES = [*PANDA.joint_names, *PANDA.held_joint_names]
OTHER_NAMES = ["wrist_a", "wrist_b"]
FRAME = "base"
N_MESSAGES = 1500
SEED = 20261215


@functools.cache
def _serializer() -> Any:
    """mcap_ros2's JointState serializer (little-endian CDR)."""
    return serialize_dynamic(TYPE, message_definition(TYPE))[TYPE]


def _big_endian(message: dict[str, Any]) -> bytes:
    """A JointState in big-endian CDR (encapsulation 00 00), by mcap_ros2's CDR writer."""
    out = io.BytesIO()
    writer = CdrWriter(out, EncapsulationKind.CDR_BE)
    writer.write_int32(message["header"]["stamp"]["sec"])
    writer.write_uint32(message["header"]["stamp"]["nanosec"])
    writer.write_string(message["header"]["frame_id"])
    writer.write_uint32(len(message["name"]))
    writer.write_string_array(message["name"])
    for field in ("position", "velocity", "effort"):
        writer.write_uint32(len(message[field]))
        writer.write_float64_array(message[field])
    return out.getvalue()


def _payload(message: dict[str, Any], variant: int) -> bytes:
    """The message encoded one of five ways, all of one layout's names, frame and widths."""
    canonical = _serializer()(message)
    if variant == 1:  # non-zero padding after the frame id ("base\0" ends at byte 21)
        assert canonical[21:24] == b"\0\0\0"
        return canonical[:21] + b"\x5a\xa5\x01" + canonical[24:]
    if variant == 2:  # padded to a multiple of 8 bytes by the middleware
        return canonical + b"\0" * (-len(canonical) % 8 or 8)
    if variant == 3:
        return _big_endian(message)
    return canonical


def _message(rng: np.random.Generator, k: int, names: list[str]) -> dict[str, Any]:
    stamp_ns = 1_700_000_000_000_000_000 + k * 1_000_000 + int(rng.integers(0, 300_000))
    n = len(names)
    effort = rng.normal(size=n)
    effort[k % n] = [-0.0, np.nan, np.inf, 5e-324][k % 4]
    position = 0.1 * rng.normal(size=n)
    if names == NAMES:  # the fingers inside their range (0..0.04 m), as the readers require
        position[-2:] = 0.02 + 0.01 * np.tanh(10.0 * position[-2:])
    return {
        "header": {
            "stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9},
            "frame_id": FRAME,
        },
        "name": names,
        "position": position.tolist(),
        "velocity": rng.normal(size=n).tolist(),
        "effort": effort.tolist(),
    }


def _write(path: Path) -> None:
    """A file whose chunks hold /joint_states back to back, then interleaved with a second
    JointState channel and a String channel, in several encodings, a few out of order."""
    rng = np.random.default_rng(SEED)
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=64 * 1024, compression=CompressionType.ZSTD,
                        index_types=IndexType.ALL)  # fmt: skip
        writer.start("ros2", "test")
        joint_schema = writer.register_schema(TYPE, "ros2msg", message_definition(TYPE).encode())
        string_schema = writer.register_schema(STRING, "ros2msg", b"string data")
        joints = writer.register_channel("/joint_states", "cdr", joint_schema)
        other = writer.register_channel("/other/joint_states", "cdr", joint_schema)
        text = writer.register_channel("/text", "cdr", string_schema)
        encode_text = serialize_dynamic(STRING, "string data")[STRING]
        for k in range(N_MESSAGES):
            log_ns = 1_000_000_000 + k * 1_000_000 + (-2_500_000 if k % 97 == 50 else 0)
            variant = 0 if k < 300 else int(rng.choice(4, p=[0.7, 0.1, 0.1, 0.1]))
            message = _message(rng, k, NAMES)
            writer.add_message(joints, log_ns, _payload(message, variant), log_ns, k)
            if k >= 300 and k % 3 == 0:
                side = _message(rng, k, OTHER_NAMES)
                writer.add_message(other, log_ns + 1, _payload(side, variant), log_ns + 1, k)
            if k >= 300 and k % 7 == 0:
                data = encode_text({"data": "x" * int(rng.integers(0, 40))})
                writer.add_message(text, log_ns + 2, data, log_ns + 2, k)
        writer.finish()


@pytest.fixture(scope="module")
def mixed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mixed") / "mixed.mcap"
    _write(path)
    return path


def _reference(path: Path, topic: str) -> dict[str, Any]:
    """mcap's reader (log-time order, CRCs checked) and mcap_ros2's decoder."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages(topics=[topic], log_time_order=True))
    return {
        "log_ns": np.array([m.log_time for _, _, m, _ in decoded], dtype=np.int64),
        "stamps_ns": np.array(
            [d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for _, _, _, d in decoded],
            dtype=np.int64,
        ),
        "names": {tuple(d.name) for _, _, _, d in decoded},
        "frame_id": {d.header.frame_id for _, _, _, d in decoded},
        **{
            field: np.array([getattr(d, field) for _, _, _, d in decoded], dtype=np.float64)
            for field in ("position", "velocity", "effort")
        },
    }


def _bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def test_the_file_mixes_layouts_spacings_and_order(mixed: Path) -> None:
    """The file is what the comparison needs: chunks with /joint_states both back to back
    and interleaved, messages of other lengths and layouts, log times out of order."""
    payloads: list[bytes] = []
    with open(mixed, "rb") as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None and len(summary.chunk_indexes) >= 4
        stream.seek(0)
        times = [m.log_time for _, _, m in make_reader(stream).iter_messages(
            topics=["/joint_states"], log_time_order=False)]  # fmt: skip
        stream.seek(0)
        payloads = [m.data for _, _, m in make_reader(stream).iter_messages(
            topics=["/joint_states"])]  # fmt: skip
    assert any(b < a for a, b in itertools.pairwise(times))
    assert len({len(p) for p in payloads}) == 2
    assert len({p[1] for p in payloads}) == 2  # both endiannesses


@pytest.mark.parametrize("topic", ["/joint_states", "/other/joint_states"])
def test_read_joint_states_is_mcap_and_mcap_ros2_bit_for_bit(mixed: Path, topic: str) -> None:
    expected = _reference(mixed, topic)
    log_ns, batch = read_joint_states(mixed, topic)
    np.testing.assert_array_equal(log_ns, expected["log_ns"])
    np.testing.assert_array_equal(batch.stamps_ns, expected["stamps_ns"])
    assert {batch.names} == expected["names"] and {batch.frame_id} == expected["frame_id"]
    for field in ("position", "velocity", "effort"):
        np.testing.assert_array_equal(_bits(getattr(batch, field)), _bits(expected[field]))


def test_iter_joint_states_is_the_same_messages_in_file_order(mixed: Path) -> None:
    with open(mixed, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages(topics=["/joint_states"],
                                                    log_time_order=False))  # fmt: skip
    parts = list(iter_joint_states(mixed, "/joint_states"))
    assert len(parts) >= 4
    np.testing.assert_array_equal(np.concatenate([t for t, _ in parts]),
                                  [m.log_time for _, _, m, _ in decoded])  # fmt: skip
    velocity = np.concatenate([b.velocity for _, b in parts])
    np.testing.assert_array_equal(_bits(velocity), _bits([d.velocity for *_, d in decoded]))


@pytest.mark.parametrize("read", [load_trajectory, lambda p: read_recording(p).trajectory])
def test_trajectory_is_mcap_and_mcap_ros2_bit_for_bit(mixed: Path, read: Any) -> None:
    expected = _reference(mixed, "/joint_states")
    trajectory = read(mixed)
    dof = PANDA.dof
    # As the module docstring says: log-time order, then the stamps' order where messages
    # were recorded a few periods out of it (every 97th here, 2.5 ms early), times the stamps.
    stamps, log_ns = expected["stamps_ns"], expected["log_ns"]
    order = np.argsort(stamps, kind="stable")
    assert not np.array_equal(order, np.arange(len(order)))  # the file has such messages
    assert np.max(np.abs(stamps[order] - stamps)) <= 4 * np.median(np.diff(stamps[order]))
    position = expected["position"][order]
    np.testing.assert_array_equal(_bits(trajectory.q_rad), _bits(position[:, :dof]))
    np.testing.assert_array_equal(_bits(trajectory.finger_m), _bits(position[:, dof:]))
    times = stamps[order]
    np.testing.assert_array_equal(trajectory.time_s, (times - times[0]) / 1e9)
    assert trajectory.t0_ns == int(log_ns[0])


@pytest.mark.parametrize("spacing", ["back to back", "even gaps", "uneven", "one row"])
def test_gathered_rows_are_the_byte_runs(spacing: str) -> None:
    """cdr.gather_rows gives buffer[start : start + length] per row, view or copy."""
    rng = np.random.default_rng(SEED)
    buffer = rng.integers(0, 256, size=20_000, dtype=np.uint8).tobytes()
    length = 37
    starts = {
        "back to back": 11 + length * np.arange(300),
        "even gaps": 5 + (length + 13) * np.arange(300),
        "uneven": np.sort(rng.choice(len(buffer) - length, size=300, replace=False)),
        "one row": np.array([len(buffer) - length]),
    }[spacing].astype(np.int64)
    rows = cdr.gather_rows(buffer, starts, length)
    assert rows.shape == (len(starts), length)
    assert spacing == "uneven" or not rows.flags.writeable  # a view of the buffer: read-only
    assert [row.tobytes() for row in rows] == [buffer[a : a + length] for a in starts.tolist()]
