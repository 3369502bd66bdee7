"""Vectorised CDR codecs: ``sensor_msgs/msg/JointState`` both ways, and encoders for the
fixed-layout messages of a recording (``tf2_msgs/msg/TFMessage``,
``geometry_msgs/msg/PoseStamped``, ``geometry_msgs/msg/WrenchStamped``).

ROS 2 messages travel as CDR (XCDR1): a 4-byte encapsulation header (``00 01 00 00`` for
little-endian), then the fields in order, each primitive aligned to its own size counted from
the byte after the header. A string is a uint32 length that counts a terminating NUL, then
the bytes and the NUL; a sequence is a uint32 element count, then the elements (float64
elements aligned to 8). A JointState is::

    int32 header.stamp.sec, uint32 header.stamp.nanosec, string header.frame_id,
    string[] name, float64[] position, float64[] velocity, float64[] effort

Within one recording every message has the same frame id, joint names and array widths, so
every message has the same byte layout and only the stamp and the float64 data differ. The
encoder therefore fills one constant template per batch and writes the stamps and arrays
through strided numpy views; the decoder parses the first message carefully, then decodes
all messages with the same layout at once, as an (N, length) block gathered from the buffer
that holds them (:func:`decode_joint_states_at`: a decompressed chunk, read without a
``bytes`` object per message), and parses the rest one by one. The encoder's output is
byte-identical to ``mcap_ros2``'s serializer.

The other encoders work the same way: within a batch every TFMessage has the same frame
names (so the same string padding), every PoseStamped or WrenchStamped the same frame id;
one template is filled through strided views. Each encoder has a ``*_block`` twin that
returns the batch as one (N, L) ``uint8`` array (one row per message), which
:mod:`labanrec.io.mcapfile` writes without splitting it into ``bytes`` objects.
:func:`decode_pose_positions` reads the positions of PoseStamped messages (the virtual
hand's, for ``labanrec view``), each message bounds-checked as a JointState is.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt

from labanrec.errors import InputError, JointLayoutChanged, RecordingFormatError

FloatArray = npt.NDArray[np.float64]
Int64Array = npt.NDArray[np.int64]
UInt8Array = npt.NDArray[np.uint8]
BoolArray = npt.NDArray[np.bool_]
Payload = bytes | bytearray | memoryview

TYPE_NAME = "sensor_msgs/msg/JointState"
"""The ROS 2 type this module encodes and decodes."""

TF_MESSAGE_TYPE = "tf2_msgs/msg/TFMessage"
POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
WRENCH_STAMPED_TYPE = "geometry_msgs/msg/WrenchStamped"

NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1
_MAX_TRAILING_BYTES = 7
"""Bytes tolerated after the last field (some middlewares pad messages to 4 or 8 bytes)."""

_HEADER_LE = b"\x00\x01\x00\x00"
_FIELDS = ("position", "velocity", "effort")


@dataclass(frozen=True, eq=False)
class JointStateBatch:
    """Decoded JointState messages, one row per message.

    The arrays are read-only. A field that is absent from the messages (an empty sequence,
    as for velocity or effort when a recorder leaves them out) has width 0.

    Attributes:
        stamps_ns: ``header.stamp`` of each message (N,), int64 nanoseconds.
        names: Joint names, the same in every message.
        position: Joint positions (N, J) or (N, 0), float64, radians (metres for prismatic
            joints).
        velocity: Joint velocities (N, J) or (N, 0), float64, rad/s (m/s).
        effort: Joint efforts (N, J) or (N, 0), float64, N·m (N).
        frame_id: ``header.frame_id``, the same in every message.
    """

    stamps_ns: Int64Array
    names: tuple[str, ...]
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray
    frame_id: str = ""

    def __len__(self) -> int:
        """Number of messages."""
        return int(self.stamps_ns.shape[0])

    def rows(self, index: BoolArray | npt.NDArray[np.intp]) -> JointStateBatch:
        """The messages ``index`` selects (a mask, or an order), as a batch of their own."""
        return replace(self, stamps_ns=self.stamps_ns[index], position=self.position[index],
                       velocity=self.velocity[index], effort=self.effort[index])  # fmt: skip


@dataclass(frozen=True)
class _Layout:
    """Byte layout shared by all messages with the same frame id, names and widths.

    Attributes:
        template: A whole message with this layout, CDR header included (its stamp and
            float64 data bytes are not part of the layout).
        data_offsets: Byte offset of the first float64 of position, velocity and effort
            (meaningful only where the width is non-zero).
        widths: Element counts of position, velocity and effort.
    """

    template: bytes
    data_offsets: tuple[int, int, int]
    widths: tuple[int, int, int]

    @functools.cached_property
    def structure_spans(self) -> tuple[tuple[int, int], ...]:
        """Byte ranges [start, stop) that do not hold the stamp or float64 data."""
        data = [(4, 12)] + [
            (off, off + 8 * width)
            for off, width in zip(self.data_offsets, self.widths, strict=True)
            if width
        ]
        spans = []
        start = 0
        for begin, end in data:
            if begin > start:
                spans.append((start, begin))
            start = end
        if start < len(self.template):
            spans.append((start, len(self.template)))
        return tuple(spans)


def _check_text(value: object, what: str) -> bytes:
    if not isinstance(value, str):
        raise InputError(f"{what} must be a string, got {type(value).__name__}")
    if "\x00" in value:
        raise InputError(f"{what} must not contain a NUL character: {value!r}")
    return value.encode("utf-8")


def _build_layout(frame_id: str, names: Sequence[str], widths: tuple[int, int, int]) -> _Layout:
    buf = bytearray(_HEADER_LE)

    def align(size: int) -> None:
        buf.extend(bytes(-(len(buf) - 4) % size))

    def put_uint32(value: int) -> None:
        align(4)
        buf.extend(struct.pack("<I", value))

    def put_string(data: bytes) -> None:
        put_uint32(len(data) + 1)
        buf.extend(data)
        buf.append(0)

    buf.extend(bytes(8))  # stamp.sec, stamp.nanosec
    put_string(_check_text(frame_id, "frame_id"))
    put_uint32(len(names))
    for k, name in enumerate(names):
        put_string(_check_text(name, f"joint name {k}"))
    offsets = []
    for width in widths:
        put_uint32(width)
        if width:
            align(8)
        offsets.append(len(buf))
        buf.extend(bytes(8 * width))
    return _Layout(bytes(buf), (offsets[0], offsets[1], offsets[2]), widths)


_cached_layout = functools.lru_cache(maxsize=64)(_build_layout)
""":func:`_build_layout`, remembered: a recorder encodes the same layout block after block."""


def _as_matrix(
    values: npt.ArrayLike | None, n_messages: int, n_joints: int, what: str
) -> FloatArray | None:
    """``values`` as a float64 (N, J) array, or None for an absent (or width-0) field."""
    if values is None:
        return None
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} is not a numeric array: {exc}") from None
    if array.ndim == 2 and array.shape[0] == n_messages and array.shape[1] == 0:
        return None
    if array.shape != (n_messages, n_joints):
        raise InputError(
            f"{what} has shape {array.shape}, expected ({n_messages}, {n_joints}) "
            "(messages, joints)"
        )
    return array


def encode_joint_states(
    stamps_ns: npt.ArrayLike,
    names: Sequence[str],
    position: npt.ArrayLike,
    velocity: npt.ArrayLike | None = None,
    effort: npt.ArrayLike | None = None,
    frame_id: str = "",
) -> list[bytes]:
    """Serialise a batch of JointState messages to CDR (little-endian, with header).

    Args:
        stamps_ns: ``header.stamp`` of each message (N,), integer nanoseconds, in
            [0, 2**31) seconds.
        names: Joint names (J), the same for every message.
        position: Joint positions (N, J), radians (metres for prismatic joints).
        velocity: Joint velocities (N, J), rad/s, or None (or an (N, 0) array) for an empty
            sequence.
        effort: Joint efforts (N, J), N·m, or None (or an (N, 0) array) for an empty
            sequence.
        frame_id: ``header.frame_id`` of every message.

    Returns:
        N payloads, byte-identical to what ``mcap_ros2``'s serializer produces.

    Raises:
        InputError: The shapes do not agree, a stamp is out of range, or a name is not a
            NUL-free string.
    """
    return split_rows(
        encode_joint_states_block(stamps_ns, names, position, velocity, effort, frame_id)
    )


def encode_joint_states_block(
    stamps_ns: npt.ArrayLike,
    names: Sequence[str],
    position: npt.ArrayLike,
    velocity: npt.ArrayLike | None = None,
    effort: npt.ArrayLike | None = None,
    frame_id: str = "",
) -> UInt8Array:
    """:func:`encode_joint_states` as one (N, L) ``uint8`` array, a message per row.

    Args:
        stamps_ns: ``header.stamp`` of each message (N,), integer nanoseconds, in
            [0, 2**31) seconds.
        names: Joint names (J), the same for every message.
        position: Joint positions (N, J), radians (metres for prismatic joints).
        velocity: Joint velocities (N, J), rad/s, or None (or an (N, 0) array) for an empty
            sequence.
        effort: Joint efforts (N, J), N·m, or None (or an (N, 0) array) for an empty
            sequence.
        frame_id: ``header.frame_id`` of every message.

    Returns:
        The N payloads (rows of L bytes), byte-identical to ``mcap_ros2``'s serializer.

    Raises:
        InputError: As :func:`encode_joint_states`.
    """
    stamps = _stamp_vector(stamps_ns)
    names = tuple(names)
    n_messages, n_joints = int(stamps.shape[0]), len(names)
    pos = _as_matrix(position, n_messages, n_joints, "position")
    vel = _as_matrix(velocity, n_messages, n_joints, "velocity")
    eff = _as_matrix(effort, n_messages, n_joints, "effort")
    if pos is None and n_joints:
        raise InputError("position must not be empty")
    arrays = (pos, vel, eff)
    widths = (
        0 if pos is None else n_joints,
        0 if vel is None else n_joints,
        0 if eff is None else n_joints,
    )
    try:
        layout = _cached_layout(frame_id, names, widths)
    except TypeError:  # an unhashable name: let the uncached build report it
        layout = _build_layout(frame_id, names, widths)
    out = _filled(layout.template, n_messages)
    if n_messages == 0:
        return out
    _put_stamps(out, 4, stamps)
    for array, offset, width in zip(arrays, layout.data_offsets, widths, strict=True):
        if array is not None and width:
            out[:, offset : offset + 8 * width].view("<f8")[:] = array
    return out


def split_rows(block: UInt8Array) -> list[bytes]:
    """The rows of an (N, L) ``uint8`` array as N ``bytes`` objects of L bytes."""
    n_rows, length = block.shape
    data = block.tobytes()
    return [data[start : start + length] for start in range(0, n_rows * length, length)]


# --------------------------------------------------------------------------- fixed layouts


def _stamp_vector(stamps_ns: npt.ArrayLike) -> npt.NDArray[np.integer]:
    """``stamps_ns`` as a one-dimensional integer array (not yet range-checked)."""
    stamps = np.asarray(stamps_ns)
    if stamps.ndim != 1:
        raise InputError(f"stamps_ns must be one-dimensional, got shape {stamps.shape}")
    if stamps.size and not np.issubdtype(stamps.dtype, np.integer):
        raise InputError(f"stamps_ns must hold integer nanoseconds, got dtype {stamps.dtype}")
    return stamps


def _split_stamps(stamps: npt.NDArray[np.integer]) -> tuple[Int64Array, Int64Array]:
    """Integer nanoseconds (N,) as ``builtin_interfaces/Time`` (sec, nanosec) columns.

    Raises:
        InputError: A stamp is outside [0, 2**31) seconds.
    """
    stamps64 = stamps.astype(np.int64)
    if stamps64.min() < 0 or stamps64.max() > _INT32_MAX * NS_PER_S + NS_PER_S - 1:
        raise InputError("stamps_ns must lie in [0, 2**31) seconds")
    sec, nanosec = np.divmod(stamps64, NS_PER_S)
    return sec, nanosec


def _filled(template: bytes, n_messages: int) -> UInt8Array:
    """An (N, L) array with ``template`` (L bytes) in every row."""
    out = np.empty((n_messages, len(template)), dtype=np.uint8)
    out[:] = np.frombuffer(template, dtype=np.uint8)
    return out


def _put_stamps(out: UInt8Array, offset: int, stamps: npt.NDArray[np.integer]) -> None:
    """Write a ``builtin_interfaces/Time`` (int32 sec, uint32 nanosec) at ``offset`` of each row.

    Raises:
        InputError: A stamp is outside [0, 2**31) seconds.
    """
    sec, nanosec = _split_stamps(stamps)
    out[:, offset : offset + 4].view("<i4")[:, 0] = sec
    out[:, offset + 4 : offset + 8].view("<u4")[:, 0] = nanosec


class _Template:
    """Builds one little-endian CDR message, recording where the per-message values go.

    Offsets count from the start of the payload (CDR header included); alignment counts
    from the byte after the header, as in ``mcap_ros2``'s writer.
    """

    def __init__(self) -> None:
        self.buf = bytearray(_HEADER_LE)
        self.stamps: list[int] = []
        self.floats: list[int] = []

    def _align(self, size: int) -> None:
        self.buf.extend(bytes(-(len(self.buf) - 4) % size))

    def uint32(self, value: int) -> None:
        """Append a constant uint32."""
        self._align(4)
        self.buf.extend(struct.pack("<I", value))

    def string(self, data: bytes) -> None:
        """Append a constant string (uint32 length counting the NUL, the bytes, a NUL)."""
        self.uint32(len(data) + 1)
        self.buf.extend(data)
        self.buf.append(0)

    def stamp(self) -> None:
        """Append a per-message ``builtin_interfaces/Time``."""
        self._align(4)
        self.stamps.append(len(self.buf))
        self.buf.extend(bytes(8))

    def float64s(self, count: int) -> None:
        """Append ``count`` consecutive per-message float64."""
        self._align(8)
        self.floats.extend(range(len(self.buf), len(self.buf) + 8 * count, 8))
        self.buf.extend(bytes(8 * count))

    def layout(self) -> _FixedLayout:
        """The finished layout."""
        return _FixedLayout(
            bytes(self.buf),
            np.array([(offset - 4) // 4 for offset in self.stamps], dtype=np.intp),
            np.array([(offset - 4) // 8 for offset in self.floats], dtype=np.intp),
        )


@dataclass(frozen=True, eq=False)
class _FixedLayout:
    """A message whose only per-message values are stamps and float64s.

    Attributes:
        template: The message with zero stamps and floats, CDR header included.
        sec_words: Index of each stamp's ``sec`` among the uint32 words after the CDR
            header (its ``nanosec`` is the next word).
        float_words: Index of each float64, in input order, among the 8-byte words after
            the CDR header (each one is 8-aligned there).
    """

    template: bytes
    sec_words: npt.NDArray[np.intp]
    float_words: npt.NDArray[np.intp]

    def fill(self, stamps: npt.NDArray[np.integer], floats: FloatArray) -> UInt8Array:
        """Messages (N, L) with every stamp of message n = ``stamps[n]``, floats (N, K).

        Raises:
            InputError: A stamp is outside [0, 2**31) seconds.
        """
        out = _filled(self.template, int(stamps.shape[0]))
        if out.shape[0] == 0:
            return out
        sec, nanosec = _split_stamps(stamps)
        body = out[:, 4:]
        words = body[:, : 4 * (body.shape[1] // 4)].view("<u4")
        words[:, self.sec_words] = sec.astype(np.uint32)[:, None]
        words[:, self.sec_words + 1] = nanosec.astype(np.uint32)[:, None]
        body[:, : 8 * (body.shape[1] // 8)].view("<f8")[:, self.float_words] = floats
        return out


def _frame_names(names: Sequence[str], what: str) -> tuple[str, ...]:
    """``names`` as a tuple of NUL-free strings."""
    result = tuple(names)
    for k, name in enumerate(result):
        _check_text(name, f"{what} {k}")
    return result


@functools.lru_cache(maxsize=64)
def _tf_layout(parents: tuple[str, ...], children: tuple[str, ...]) -> _FixedLayout:
    """TFMessage layout: per transform a stamp and 7 floats (translation xyz, rotation xyzw)."""
    template = _Template()
    template.uint32(len(parents))
    for parent, child in zip(parents, children, strict=True):
        template.stamp()
        template.string(parent.encode("utf-8"))
        template.string(child.encode("utf-8"))
        template.float64s(7)
    return template.layout()


@functools.lru_cache(maxsize=64)
def _stamped_layout(frame_id: str, n_floats: int) -> _FixedLayout:
    """Layout of a std_msgs/Header followed by ``n_floats`` float64 (PoseStamped, ...)."""
    template = _Template()
    template.stamp()
    template.string(frame_id.encode("utf-8"))
    template.float64s(n_floats)
    return template.layout()


def _float_array(values: npt.ArrayLike, shape: tuple[int, ...], what: str) -> FloatArray:
    """``values`` as a float64 array of exactly ``shape``."""
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} is not a numeric array: {exc}") from None
    if array.shape != shape:
        raise InputError(f"{what} has shape {array.shape}, expected {shape}")
    return array


def encode_tf_messages(
    stamps_ns: npt.ArrayLike,
    parent_frames: Sequence[str],
    child_frames: Sequence[str],
    translation_m: npt.ArrayLike,
    rotation_xyzw: npt.ArrayLike,
) -> list[bytes]:
    """Serialise a batch of ``tf2_msgs/msg/TFMessage`` to CDR (little-endian, with header).

    Message n holds J ``geometry_msgs/TransformStamped``; transform j has
    ``header.stamp = stamps_ns[n]``, ``header.frame_id = parent_frames[j]``,
    ``child_frame_id = child_frames[j]`` and the transform ``translation_m[n, j]``,
    ``rotation_xyzw[n, j]``.

    Args:
        stamps_ns: Stamps (N,), integer nanoseconds, in [0, 2**31) seconds.
        parent_frames: Parent frame of each transform (J).
        child_frames: Child frame of each transform (J).
        translation_m: Translations (N, J, 3), metres.
        rotation_xyzw: Rotations as quaternions (x, y, z, w) (N, J, 4), unit-free.

    Returns:
        N payloads, byte-identical to what ``mcap_ros2``'s serializer produces.

    Raises:
        InputError: The shapes do not agree, a stamp is out of range, or a frame name is
            not a NUL-free string.
    """
    return split_rows(
        encode_tf_messages_block(
            stamps_ns, parent_frames, child_frames, translation_m, rotation_xyzw
        )
    )


def encode_tf_messages_block(
    stamps_ns: npt.ArrayLike,
    parent_frames: Sequence[str],
    child_frames: Sequence[str],
    translation_m: npt.ArrayLike,
    rotation_xyzw: npt.ArrayLike,
) -> UInt8Array:
    """:func:`encode_tf_messages` as one (N, L) ``uint8`` array, a message per row.

    Raises:
        InputError: As :func:`encode_tf_messages`.
    """
    stamps = _stamp_vector(stamps_ns)
    parents = _frame_names(parent_frames, "parent frame")
    children = _frame_names(child_frames, "child frame")
    if len(parents) != len(children):
        raise InputError(
            f"{len(parents)} parent frames but {len(children)} child frames (one per transform)"
        )
    n_messages, n_transforms = int(stamps.shape[0]), len(parents)
    translation = _float_array(translation_m, (n_messages, n_transforms, 3), "translation_m")
    rotation = _float_array(rotation_xyzw, (n_messages, n_transforms, 4), "rotation_xyzw")
    floats = np.concatenate((translation, rotation), axis=2).reshape(n_messages, 7 * n_transforms)
    return _tf_layout(parents, children).fill(stamps, floats)


def _stamped_block(
    stamps_ns: npt.ArrayLike,
    frame_id: str,
    vectors: tuple[npt.ArrayLike, npt.ArrayLike],
    names: tuple[str, str],
    widths: tuple[int, int],
) -> UInt8Array:
    """Messages of a header and two float64 vectors (PoseStamped, WrenchStamped) (N, L)."""
    stamps = _stamp_vector(stamps_ns)
    _check_text(frame_id, "frame_id")
    n_messages = int(stamps.shape[0])
    first = _float_array(vectors[0], (n_messages, widths[0]), names[0])
    second = _float_array(vectors[1], (n_messages, widths[1]), names[1])
    layout = _stamped_layout(frame_id, widths[0] + widths[1])
    return layout.fill(stamps, np.concatenate((first, second), axis=1))


def encode_pose_stamped(
    stamps_ns: npt.ArrayLike,
    frame_id: str,
    position_m: npt.ArrayLike,
    orientation_xyzw: npt.ArrayLike,
) -> list[bytes]:
    """Serialise a batch of ``geometry_msgs/msg/PoseStamped`` to CDR (little-endian).

    Args:
        stamps_ns: ``header.stamp`` of each message (N,), integer nanoseconds, in
            [0, 2**31) seconds.
        frame_id: ``header.frame_id`` of every message.
        position_m: Positions (N, 3), metres.
        orientation_xyzw: Orientations as quaternions (x, y, z, w) (N, 4), unit-free.

    Returns:
        N payloads, byte-identical to what ``mcap_ros2``'s serializer produces.

    Raises:
        InputError: The shapes do not agree, a stamp is out of range, or ``frame_id`` is
            not a NUL-free string.
    """
    return split_rows(encode_pose_stamped_block(stamps_ns, frame_id, position_m, orientation_xyzw))


def encode_pose_stamped_block(
    stamps_ns: npt.ArrayLike,
    frame_id: str,
    position_m: npt.ArrayLike,
    orientation_xyzw: npt.ArrayLike,
) -> UInt8Array:
    """:func:`encode_pose_stamped` as one (N, L) ``uint8`` array, a message per row.

    Raises:
        InputError: As :func:`encode_pose_stamped`.
    """
    return _stamped_block(
        stamps_ns,
        frame_id,
        (position_m, orientation_xyzw),
        ("position_m", "orientation_xyzw"),
        (3, 4),
    )


def encode_wrench_stamped(
    stamps_ns: npt.ArrayLike,
    frame_id: str,
    force_n: npt.ArrayLike,
    torque_nm: npt.ArrayLike,
) -> list[bytes]:
    """Serialise a batch of ``geometry_msgs/msg/WrenchStamped`` to CDR (little-endian).

    Args:
        stamps_ns: ``header.stamp`` of each message (N,), integer nanoseconds, in
            [0, 2**31) seconds.
        frame_id: ``header.frame_id`` of every message.
        force_n: Forces (N, 3), newtons.
        torque_nm: Torques (N, 3), N·m.

    Returns:
        N payloads, byte-identical to what ``mcap_ros2``'s serializer produces.

    Raises:
        InputError: The shapes do not agree, a stamp is out of range, or ``frame_id`` is
            not a NUL-free string.
    """
    return split_rows(encode_wrench_stamped_block(stamps_ns, frame_id, force_n, torque_nm))


def encode_wrench_stamped_block(
    stamps_ns: npt.ArrayLike,
    frame_id: str,
    force_n: npt.ArrayLike,
    torque_nm: npt.ArrayLike,
) -> UInt8Array:
    """:func:`encode_wrench_stamped` as one (N, L) ``uint8`` array, a message per row.

    Raises:
        InputError: As :func:`encode_wrench_stamped`.
    """
    return _stamped_block(
        stamps_ns, frame_id, (force_n, torque_nm), ("force_n", "torque_nm"), (3, 3)
    )


class _Parsed:
    """One carefully parsed message."""

    __slots__ = ("arrays", "frame_id", "layout", "names", "stamp_ns")

    def __init__(
        self,
        stamp_ns: int,
        frame_id: str,
        names: tuple[str, ...],
        arrays: tuple[FloatArray, FloatArray, FloatArray],
        layout: _Layout,
    ) -> None:
        self.stamp_ns = stamp_ns
        self.frame_id = frame_id
        self.names = names
        self.arrays = arrays
        self.layout = layout


class _Reader:
    """Bounds-checked sequential reads from one CDR payload."""

    def __init__(self, data: bytes, index: int, message_type: str = "JointState") -> None:
        self.data = data
        self.index = index
        self.message_type = message_type
        self.pos = 4
        if len(data) < 4:
            raise self.error(f"payload is {len(data)} bytes, shorter than the CDR header")
        if data[0] != 0 or data[1] not in (0, 1):
            raise self.error(
                f"unsupported CDR encapsulation 0x{data[0]:02x}{data[1]:02x} "
                "(expected 0x0001, little-endian plain CDR)"
            )
        self.order = "<" if data[1] == 1 else ">"
        self.u32 = struct.Struct(self.order + "I")
        self.i32 = struct.Struct(self.order + "i")

    def error(self, problem: str) -> RecordingFormatError:
        return RecordingFormatError(f"{self.message_type} message {self.index}: {problem}")

    def left(self) -> int:
        return len(self.data) - self.pos

    def align(self, size: int) -> None:
        self.pos += -(self.pos - 4) % size

    def need(self, size: int, what: str) -> None:
        if size > self.left():
            raise self.error(
                f"truncated: {what} needs {size} bytes at offset {self.pos}, "
                f"{max(self.left(), 0)} left"
            )

    def uint32(self, what: str) -> int:
        self.align(4)
        self.need(4, what)
        (value,) = self.u32.unpack_from(self.data, self.pos)
        self.pos += 4
        return int(value)

    def int32(self, what: str) -> int:
        self.align(4)
        self.need(4, what)
        (value,) = self.i32.unpack_from(self.data, self.pos)
        self.pos += 4
        return int(value)

    def string(self, what: str) -> str:
        length = self.uint32(f"{what} length")
        if length == 0:  # some serializers write an empty string without its NUL
            return ""
        self.need(length, f"{what} ({length} bytes)")
        raw = self.data[self.pos : self.pos + length]
        self.pos += length
        if raw[-1] != 0:
            raise self.error(f"{what} is not NUL-terminated")
        try:
            return raw[:-1].decode("utf-8")
        except UnicodeDecodeError:
            raise self.error(f"{what} is not valid UTF-8") from None

    def float64s(self, what: str) -> FloatArray:
        count = self.uint32(f"{what} count")
        if count == 0:
            return np.zeros(0, dtype=np.float64)
        self.align(8)
        self.need(8 * count, f"{what} ({count} float64)")
        values = np.frombuffer(self.data, dtype=self.order + "f8", count=count, offset=self.pos)
        self.pos += 8 * count
        return values.astype(np.float64)


def _parse_one(payload: bytes, index: int) -> _Parsed:
    """Parse one JointState payload, checking every length against the bytes left."""
    reader = _Reader(payload, index)
    sec = reader.int32("header.stamp.sec")
    nanosec = reader.uint32("header.stamp.nanosec")
    frame_id = reader.string("header.frame_id")
    count = reader.uint32("name count")
    if 4 * count > reader.left():
        raise reader.error(f"name count {count} exceeds the {reader.left()} bytes left")
    names = tuple(reader.string(f"name[{k}]") for k in range(count))
    offsets = []
    arrays = []
    for field in _FIELDS:
        array = reader.float64s(field)
        offsets.append(reader.pos - 8 * array.shape[0])
        arrays.append(array)
    trailing = reader.left()
    if trailing > _MAX_TRAILING_BYTES:
        raise reader.error(f"{trailing} unexpected bytes after the last field")
    widths = (arrays[0].shape[0], arrays[1].shape[0], arrays[2].shape[0])
    for field, width in zip(_FIELDS, widths, strict=True):
        if width not in (0, len(names)):
            raise reader.error(f"{len(names)} joint names but {width} {field} values")
    layout = _Layout(payload, (offsets[0], offsets[1], offsets[2]), widths)
    return _Parsed(
        sec * NS_PER_S + nanosec, frame_id, names, (arrays[0], arrays[1], arrays[2]), layout
    )


def _read_only(array: npt.NDArray[np.generic]) -> None:
    array.setflags(write=False)


def decode_pose_positions(payloads: Sequence[Payload]) -> FloatArray:
    """The positions (N, 3) of CDR ``geometry_msgs/msg/PoseStamped`` payloads.

    Each payload is read as :func:`decode_joint_states` reads one: the header's stamp and
    frame id, every length checked against the bytes left, then the pose's seven float64
    (position and orientation) at their 8-byte alignment; the positions are returned.

    Raises:
        RecordingFormatError: A payload is truncated or malformed.
    """
    out = np.empty((len(payloads), 3), dtype=np.float64)
    for index, payload in enumerate(payloads):
        reader = _Reader(bytes(payload), index, "PoseStamped")
        reader.int32("header.stamp.sec")
        reader.uint32("header.stamp.nanosec")
        reader.string("header.frame_id")
        reader.align(8)
        reader.need(7 * 8, "pose (7 float64)")
        out[index] = np.frombuffer(reader.data, dtype=reader.order + "f8", count=3,
                                   offset=reader.pos)  # fmt: skip
    return out


def byte_rows(buffer: Payload, starts: Int64Array, length: int) -> UInt8Array | None:
    """The byte runs ``buffer[start : start + length]`` as a read-only (N, length) view of
    ``buffer`` when they are evenly spaced (records back to back in a chunk), else None.

    The caller guarantees that every run lies inside ``buffer``.
    """
    n_rows = len(starts)
    if n_rows == 0:
        return None
    steps = starts[1:] - starts[:-1]
    step = int(steps[0]) if n_rows > 1 else length
    if step <= 0 or not bool((steps == step).all()):
        return None
    rows: UInt8Array = np.ndarray(
        (n_rows, length), dtype=np.uint8, buffer=buffer, offset=int(starts[0]), strides=(step, 1)
    )
    rows.setflags(write=False)
    return rows


def gather_rows(buffer: Payload, starts: Int64Array, length: int) -> UInt8Array:
    """The byte runs ``buffer[start : start + length]`` as an (N, length) array: a view
    where they are evenly spaced (:func:`byte_rows`), else a copy of the N rows taken from
    the view of every ``length``-byte window of ``buffer`` (no (N, length) index array).

    The caller guarantees that every run lies inside ``buffer``.
    """
    rows = byte_rows(buffer, starts, length)
    if rows is not None:
        return rows
    data = np.frombuffer(buffer, dtype=np.uint8)
    if len(starts) == 0 or data.size < length:
        return np.zeros((0, length), dtype=np.uint8)
    windows: UInt8Array = np.ndarray(
        (data.size - length + 1, length), dtype=np.uint8, buffer=data, strides=(1, 1)
    )
    return windows[starts]


def decode_joint_states(payloads: Sequence[Payload]) -> JointStateBatch:
    """Decode a batch of CDR JointState payloads (:func:`decode_joint_states_at` of the
    payloads joined).

    Args:
        payloads: One CDR payload (header included) per message.

    Returns:
        The messages as arrays, in input order.

    Raises:
        RecordingFormatError: A payload is truncated or malformed, or the joint names, the
            frame id or the array widths change between messages.
    """
    items = [p if isinstance(p, bytes) else bytes(p) for p in payloads]
    lengths = np.fromiter(map(len, items), dtype=np.int64, count=len(items))
    ends = np.cumsum(lengths)
    return decode_joint_states_at(b"".join(items), ends - lengths, ends)


def decode_joint_states_at(buffer: bytes, starts: Int64Array, ends: Int64Array) -> JointStateBatch:
    """Decode the CDR JointState payloads ``buffer[starts[i] : ends[i]]`` (a decompressed
    chunk and where its messages of one channel lie), without copying them out one by one:
    :meth:`JointStateDecoder.decode_at` of a new decoder.

    Raises:
        ValueError: ``starts`` and ``ends`` are not payloads inside ``buffer``.
        RecordingFormatError: A payload is truncated or malformed, or the joint names, the
            frame id or the array widths change between messages.
    """
    return JointStateDecoder().decode_at(buffer, starts, ends)


def decode_joint_state_groups_at(
    buffer: bytes, starts: Int64Array, ends: Int64Array
) -> list[tuple[Int64Array, JointStateBatch]]:
    """The CDR JointState payloads ``buffer[starts[i] : ends[i]]`` of a channel on which
    several publishers share a topic (an arm's and a gripper's JointStates on
    ``/joint_states``): one (rows, batch) per kind of message (joint names, frame id and
    array widths), each decoded as :func:`decode_joint_states_at` decodes one kind, in the
    order the kinds first appear.

    Raises:
        RecordingFormatError: a payload is truncated or malformed.
    """
    kinds: dict[tuple[object, ...], list[int]] = {}
    for index, (start, end) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        parsed = _parse_one(buffer[start:end], index)
        kinds.setdefault((parsed.names, parsed.frame_id, parsed.layout.widths), []).append(index)
    out = []
    for rows in kinds.values():
        picked = np.asarray(rows, dtype=np.int64)
        out.append((picked, JointStateDecoder().decode_at(buffer, starts[picked], ends[picked])))
    return out


def _empty_batch() -> JointStateBatch:
    empty = np.zeros((0, 0), dtype=np.float64)
    stamps = np.zeros(0, dtype=np.int64)
    _read_only(empty)
    _read_only(stamps)
    return JointStateBatch(stamps, (), empty, empty, empty)


def _structure_matches(block: UInt8Array, layout: _Layout) -> BoolArray | None:
    """Which rows of ``block`` have the non-data bytes of ``layout``'s template; None
    when all do (the common case, checked on whole columns first)."""
    template = np.frombuffer(layout.template, dtype=np.uint8)
    matches: BoolArray | None = None
    for start, stop in layout.structure_spans:
        equal = block[:, start:stop] == template[start:stop]
        if not equal.all():
            rows = equal.all(axis=1)
            matches = rows if matches is None else matches & rows
    return matches


class JointStateDecoder:
    """Decodes the batches of JointState messages of one channel.

    In each batch the first message is parsed carefully; messages with its length and the
    same non-data bytes (header, frame id, names, counts, padding) are gathered from the
    buffer into one (N, length) block (a strided view where they are evenly spaced) and
    decoded together; any other message is sliced out and parsed on its own with every
    length bounds-checked. A batch whose first message has the layout of the previous
    batch's first message (the same length and non-data bytes: parsing it again would find
    the same names, frame id and offsets) reuses that parse.
    """

    def __init__(self) -> None:
        self._first: _Parsed | None = None

    def _first_of(self, buffer: bytes, start: int, end: int) -> _Parsed:
        known = self._first
        if known is not None and end - start == len(known.layout.template):
            template = known.layout.template
            if all(
                buffer[start + a : start + b] == template[a:b]
                for a, b in known.layout.structure_spans
            ):
                return known
        self._first = _parse_one(buffer[start:end], 0)
        return self._first

    def decode_at(self, buffer: bytes, starts: Int64Array, ends: Int64Array) -> JointStateBatch:
        """Decode the payloads ``buffer[starts[i] : ends[i]]``, as the class says.

        Args:
            buffer: The bytes holding the payloads.
            starts: Where each payload starts in ``buffer`` (N,), int64.
            ends: Where each ends (N,), int64; ``0 <= starts <= ends <= len(buffer)``.

        Returns:
            The messages as arrays, in input order.

        Raises:
            ValueError: ``starts`` and ``ends`` are not payloads inside ``buffer``.
            RecordingFormatError: A payload is truncated or malformed, or the joint names,
                the frame id or the array widths change between messages.
        """
        starts = np.asarray(starts, dtype=np.int64)
        ends = np.asarray(ends, dtype=np.int64)
        n_messages = len(starts)
        if starts.shape != (n_messages,) or ends.shape != (n_messages,):
            raise ValueError("starts and ends must be one-dimensional arrays of one length")
        if n_messages == 0:
            return _empty_batch()
        if int(starts.min()) < 0 or int(ends.max()) > len(buffer) or bool((ends < starts).any()):
            raise ValueError("a payload lies outside the buffer")

        first = self._first_of(buffer, int(starts[0]), int(ends[0]))
        layout = first.layout
        length = len(layout.template)
        order = "<" if layout.template[1] == 1 else ">"

        stamps = np.empty(n_messages, dtype=np.int64)
        outputs = tuple(np.empty((n_messages, w), dtype=np.float64) for w in layout.widths)

        same_length = (ends - starts) == length
        every = bool(same_length.all())
        rows = np.arange(n_messages) if every else np.flatnonzero(same_length)
        block = gather_rows(buffer, starts if every else starts[rows], length)
        matches = _structure_matches(block, layout)
        fast = block if matches is None else block[matches]
        fast_rows: slice | Int64Array = rows if matches is None else rows[matches]
        if every and matches is None:
            fast_rows = slice(None)
        sec = fast[:, 4:8].view(order + "i4")[:, 0].astype(np.int64)
        nanosec = fast[:, 8:12].view(order + "u4")[:, 0].astype(np.int64)
        stamps[fast_rows] = sec * NS_PER_S + nanosec
        for output, offset, width in zip(outputs, layout.data_offsets, layout.widths, strict=True):
            if width:
                output[fast_rows] = fast[:, offset : offset + 8 * width].view(order + "f8")

        if not isinstance(fast_rows, slice):
            slow = np.ones(n_messages, dtype=bool)
            slow[fast_rows] = False
            for index in np.flatnonzero(slow).tolist():
                parsed = _parse_one(buffer[int(starts[index]) : int(ends[index])], index)
                _check_same(first, parsed, index)
                stamps[index] = parsed.stamp_ns
                for output, array in zip(outputs, parsed.arrays, strict=True):
                    output[index] = array

        for result in (stamps, *outputs):
            _read_only(result)
        return JointStateBatch(
            stamps, first.names, outputs[0], outputs[1], outputs[2], frame_id=first.frame_id
        )


def _check_same(first: _Parsed, parsed: _Parsed, index: int) -> None:
    """Raise unless message ``index`` has the first message's names, frame id and widths."""
    if parsed.names != first.names:
        raise JointLayoutChanged(
            f"joint names change between messages (message 0 has {len(first.names)}, "
            f"message {index} has {len(parsed.names)}: {list(parsed.names)!r:.200})"
        )
    if parsed.frame_id != first.frame_id:
        raise JointLayoutChanged(
            f"header.frame_id changes between messages (message 0 has "
            f"{first.frame_id!r}, message {index} has {parsed.frame_id!r})"
        )
    if parsed.layout.widths != first.layout.widths:
        raise JointLayoutChanged(
            f"array widths (position, velocity, effort) change between messages "
            f"(message 0 has {first.layout.widths}, message {index} has {parsed.layout.widths})"
        )


def decode_string(payload: bytes, *, path: str | Path | None = None) -> str:
    """The text of one CDR ``std_msgs/msg/String`` message (``/robot_description``).

    Raises:
        RecordingFormatError: a payload too short, a length past its end, or not UTF-8.
    """
    if len(payload) < 8:
        raise RecordingFormatError("std_msgs/msg/String: message too short", path=path)
    little = payload[1] == 1
    (length,) = struct.unpack_from("<I" if little else ">I", payload, 4)
    if length < 1 or 8 + length > len(payload):
        raise RecordingFormatError("std_msgs/msg/String: length past the message", path=path)
    try:
        return payload[8 : 8 + length - 1].decode("utf-8")
    except UnicodeDecodeError:
        raise RecordingFormatError("std_msgs/msg/String: text is not UTF-8", path=path) from None
