"""Writing labanrec recordings as MCAP files, and small helpers to read them back.

A recording is an MCAP file with the ``ros2`` profile: zstd-compressed chunks, CRCs,
message and chunk indexes and a summary section with statistics. ROS 2 channels carry CDR
messages with ``ros2msg`` schemas from :mod:`labanrec.ros2msg`; labanrec's own structured
data goes on JSON channels (schema encoding ``jsonschema``, message encoding ``json``).
Metadata records store every value JSON-encoded (see ``schemas/README.md``).

The writer writes to a hidden temporary file next to the output and moves it into place
only when the recording is finished, so the output path never holds a partial file.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import struct
from collections.abc import Callable, Mapping, Sequence
from importlib import metadata as importlib_metadata
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal, TypeVar

import numpy as np
import numpy.typing as npt
import zstandard
from mcap.exceptions import McapError
from mcap.reader import McapReader, make_reader
from mcap.records import Channel, Metadata, Schema
from mcap.summary import Summary
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC, CompressionType, Writer
from mcap_ros2._dynamic import EncoderFunction, serialize_dynamic

from labanrec import cdr, ros2msg
from labanrec.cdr import JointStateBatch
from labanrec.errors import InputError, OutputExistsError, RecordingFormatError

Int64Array = npt.NDArray[np.int64]
T = TypeVar("T")

PROFILE = "ros2"
ROS2_SCHEMA_ENCODING = "ros2msg"
CDR_MESSAGE_ENCODING = "cdr"
JSON_SCHEMA_ENCODING = "jsonschema"
JSON_MESSAGE_ENCODING = "json"
JOINT_STATE_TYPE = cdr.TYPE_NAME

_UINT64_MAX = 2**64 - 1
_INFINITE = "    sec: 2147483647\n    nsec: 4294967295\n"


def _offered_qos_yaml(latched: bool) -> str:
    """The ``offered_qos_profiles`` channel metadata, as ROS 2 Humble's rosbag2 writes it.

    One reliable publisher; volatile, or transient-local for a latched topic such as
    ``/tf_static``. The integers are the rmw enum values (history 3 = unknown, as recorded
    offers carry no history; reliability 1 = reliable; durability 1 = transient local,
    2 = volatile; liveliness 1 = automatic); the durations are "infinite".
    """
    return (
        "- history: 3\n"
        "  depth: 0\n"
        "  reliability: 1\n"
        f"  durability: {1 if latched else 2}\n"
        f"  deadline:\n{_INFINITE}"
        f"  lifespan:\n{_INFINITE}"
        "  liveliness: 1\n"
        f"  liveliness_lease_duration:\n{_INFINITE}"
        "  avoid_ros_namespace_conventions: false"
    )


def _library_identifier() -> str:
    try:
        version = importlib_metadata.version("labanrec")
    except importlib_metadata.PackageNotFoundError:
        version = "0.0.0"
    return f"labanrec/{version} {LIBRARY_IDENTIFIER}"


def _json_default(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _json_text(value: object, what: str) -> str:
    """``value`` as compact, key-sorted, strict (NaN-free) JSON text."""
    try:
        return json.dumps(
            value, sort_keys=True, allow_nan=False, separators=(",", ":"), default=_json_default
        )
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} is not JSON-encodable: {exc}") from None


def _log_time(value: int, what: str = "log_time_ns") -> int:
    try:
        stamp = int(value.__index__())
    except (AttributeError, TypeError):
        raise InputError(f"{what} must be an integer, got {type(value).__name__}") from None
    if not 0 <= stamp <= _UINT64_MAX:
        raise InputError(f"{what} {stamp} is outside [0, 2**64)")
    return stamp


def _check_output(path: Path, force: bool) -> Path:
    """Check that ``path`` may be written, before anything is created; return its folder."""
    if path.is_dir():
        raise InputError("is a directory, not a recording file", path=path)
    if (path.exists() or path.is_symlink()) and not force:
        raise OutputExistsError("already exists; pass --force to overwrite it", path=path)
    parent = path.absolute().parent
    if not parent.is_dir():
        raise InputError("output directory does not exist", path=parent)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError("output directory is not writable", path=parent)
    return parent


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (best effort: not every system allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class _ChannelInfo:
    __slots__ = ("channel_id", "message_encoding", "schema_id", "schema_name")

    def __init__(
        self, channel_id: int, schema_id: int, schema_name: str, message_encoding: str
    ) -> None:
        self.channel_id = channel_id
        self.schema_id = schema_id
        self.schema_name = schema_name
        self.message_encoding = message_encoding


class RecordingWriter:
    """Writes one MCAP recording; use it as a context manager.

    On leaving the ``with`` block normally the recording is finished and moved to ``path``;
    on an exception it is aborted and nothing is left behind, except on
    :class:`KeyboardInterrupt`, where it is finished (so Ctrl-C keeps a valid file with
    everything written so far) before the interrupt goes on.

    Example::

        with RecordingWriter(Path("take.mcap")) as rec:
            rec.write_joint_states("/joint_states", stamps_ns, names, position_rad)
            rec.add_metadata("labanrec", {"expression": "wring"})

    Args:
        path: Output file.
        force: Overwrite ``path`` if it exists.
        chunk_size: Uncompressed size at which a chunk is closed, bytes.

    Raises:
        OutputExistsError: ``path`` exists and ``force`` is false.
        InputError: ``path`` is a directory, or its folder does not exist, is not writable or
            the temporary file cannot be created.
    """

    def __init__(self, path: Path | str, *, force: bool = False, chunk_size: int = 1 << 20) -> None:
        self._path = Path(path)
        self._force = force
        self._folder = _check_output(self._path, force)
        self._temp_path, self._file = self._create_temp()
        self._state: Literal["open", "finished", "aborted"] = "open"
        try:
            self._writer = Writer(
                self._file,
                chunk_size=chunk_size,
                compression=CompressionType.ZSTD,
                enable_crcs=True,
                enable_data_crcs=True,
            )
            self._writer.start(profile=PROFILE, library=_library_identifier())
        except BaseException:
            self.abort()
            raise
        self._schemas: dict[tuple[str, str, bytes], int] = {}
        self._channels: dict[str, _ChannelInfo] = {}
        self._encoders: dict[str, EncoderFunction] = {}
        self._sequences: dict[int, int] = {}
        self._message_count = 0

    def _create_temp(self) -> tuple[Path, IO[bytes]]:
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
        for _ in range(100):
            temp = self._folder / f".{self._path.name}.{secrets.token_hex(4)}.tmp"
            try:
                fd = os.open(temp, flags, 0o666)
            except FileExistsError:
                continue
            except OSError as exc:
                raise InputError(
                    f"cannot create a temporary file: {exc.strerror}", path=temp
                ) from None
            return temp, os.fdopen(fd, "wb")
        raise InputError("cannot create a unique temporary file", path=self._folder)

    # ------------------------------------------------------------------ properties

    @property
    def path(self) -> Path:
        """The output file (it exists only once the recording is finished)."""
        return self._path

    @property
    def temp_path(self) -> Path:
        """The temporary file being written (``.<name>.<random>.tmp`` next to the output)."""
        return self._temp_path

    @property
    def message_count(self) -> int:
        """Number of messages written so far, all channels together."""
        return self._message_count

    @property
    def closed(self) -> bool:
        """True once the recording is finished or aborted."""
        return self._state != "open"

    # ------------------------------------------------------------------ channels

    def _check_open(self) -> None:
        if self._state != "open":
            raise RuntimeError(f"the recording writer for {self._path} is {self._state}")

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        key = (name, encoding, data)
        schema_id = self._schemas.get(key)
        if schema_id is None:
            schema_id = int(self._writer.register_schema(name=name, encoding=encoding, data=data))
            self._schemas[key] = schema_id
        return schema_id

    def _existing(self, topic: str, schema_name: str, encoding: str) -> _ChannelInfo | None:
        if not isinstance(topic, str) or not topic:
            raise InputError(f"topic must be a non-empty string, got {topic!r}")
        info = self._channels.get(topic)
        if info is not None and (info.schema_name, info.message_encoding) != (
            schema_name,
            encoding,
        ):
            raise InputError(
                f"topic {topic} is already registered as {info.schema_name} "
                f"({info.message_encoding}), not {schema_name} ({encoding})"
            )
        return info

    def channel(self, topic: str, type_name: str, *, latched: bool = False) -> int:
        """Register (once) a ROS 2 channel and its schema.

        Args:
            topic: Topic name, e.g. ``/joint_states``.
            type_name: ROS 2 type, ``pkg/msg/Type`` (or ``pkg/Type``); it must have a
                definition in ``schemas/ros2msg``.
            latched: Record the publisher as transient-local (for ``/tf_static``-like
                topics), so ``ros2 bag play`` republishes it latched.

        Returns:
            The MCAP channel id.

        Raises:
            InputError: The topic is already registered with another type, or the type has
                no definition (:class:`~labanrec.ros2msg.UnknownMessageTypeError`).
        """
        self._check_open()
        type_name = ros2msg.canonical_type_name(type_name)
        info = self._existing(topic, type_name, CDR_MESSAGE_ENCODING)
        if info is not None:
            return info.channel_id
        definition = ros2msg.message_definition(type_name).encode("utf-8")
        schema_id = self._schema(type_name, ROS2_SCHEMA_ENCODING, definition)
        channel_id = int(
            self._writer.register_channel(
                topic=topic,
                message_encoding=CDR_MESSAGE_ENCODING,
                schema_id=schema_id,
                metadata={"offered_qos_profiles": _offered_qos_yaml(latched)},
            )
        )
        self._channels[topic] = _ChannelInfo(channel_id, schema_id, type_name, CDR_MESSAGE_ENCODING)
        self._sequences[channel_id] = 0
        return channel_id

    def json_channel(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> int:
        """Register (once) a JSON channel with a JSON Schema.

        Args:
            topic: Topic name, e.g. ``/labanrec/annotations``.
            schema_name: Name of the schema, e.g. ``labanrec.Annotation``.
            json_schema: The JSON Schema document (stored key-sorted).

        Returns:
            The MCAP channel id.

        Raises:
            InputError: The topic is already registered with another schema, or the schema
                is not JSON-encodable.
        """
        self._check_open()
        info = self._existing(topic, schema_name, JSON_MESSAGE_ENCODING)
        data = _json_text(json_schema, f"JSON schema {schema_name!r}").encode("utf-8")
        schema_id = self._schema(schema_name, JSON_SCHEMA_ENCODING, data)
        if info is not None:
            if info.schema_id != schema_id:
                raise InputError(f"topic {topic} is already registered with another JSON schema")
            return info.channel_id
        channel_id = int(
            self._writer.register_channel(
                topic=topic, message_encoding=JSON_MESSAGE_ENCODING, schema_id=schema_id
            )
        )
        self._channels[topic] = _ChannelInfo(
            channel_id, schema_id, schema_name, JSON_MESSAGE_ENCODING
        )
        self._sequences[channel_id] = 0
        return channel_id

    # ------------------------------------------------------------------ messages

    def _add(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        sequence = self._sequences[channel_id]
        self._writer.add_message(
            channel_id=channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=log_time_ns,
            sequence=sequence & 0xFFFFFFFF,
        )
        self._sequences[channel_id] = sequence + 1
        self._message_count += 1

    def write_joint_states(
        self,
        topic: str,
        stamps_ns: npt.ArrayLike,
        names: Sequence[str],
        position: npt.ArrayLike,
        velocity: npt.ArrayLike | None = None,
        effort: npt.ArrayLike | None = None,
        *,
        frame_id: str = "",
    ) -> int:
        """Write a batch of ``sensor_msgs/msg/JointState`` messages.

        Each message gets log time = publish time = its ``header.stamp``.

        Args:
            topic: Topic name, e.g. ``/joint_states``.
            stamps_ns: Stamps (N,), integer nanoseconds.
            names: Joint names (J).
            position: Joint positions (N, J), radians.
            velocity: Joint velocities (N, J), rad/s, or None for empty sequences.
            effort: Joint efforts (N, J), N·m, or None for empty sequences.
            frame_id: ``header.frame_id``.

        Returns:
            The number of messages written (N).

        Raises:
            InputError: Shapes disagree or a stamp is out of range.
        """
        self._check_open()
        payloads = cdr.encode_joint_states(
            stamps_ns, names, position, velocity, effort, frame_id=frame_id
        )
        channel_id = self.channel(topic, JOINT_STATE_TYPE)
        stamps = np.asarray(stamps_ns, dtype=np.int64).tolist()
        for stamp, data in zip(stamps, payloads, strict=True):
            self._add(channel_id, stamp, data)
        return len(payloads)

    def _encoder(self, type_name: str) -> EncoderFunction:
        encoder = self._encoders.get(type_name)
        if encoder is None:
            definition = ros2msg.message_definition(type_name)
            encoder = serialize_dynamic(type_name, definition)[type_name]
            self._encoders[type_name] = encoder
        return encoder

    def write(
        self, topic: str, type_name: str, message: Mapping[str, Any], log_time_ns: int
    ) -> None:
        """Write one ROS 2 message given as a plain dict, serialised by ``mcap_ros2``.

        Missing fields take their default (zero, empty, or the constant default such as
        ``orientation.w = 1``).

        Args:
            topic: Topic name, e.g. ``/tf``.
            type_name: ROS 2 type, ``pkg/msg/Type``.
            message: The message as nested dicts and lists.
            log_time_ns: Log (and publish) time, integer nanoseconds.

        Raises:
            InputError: The message does not fit the type, or the topic holds another type.
        """
        self._check_open()
        log_time_ns = _log_time(log_time_ns)
        type_name = ros2msg.canonical_type_name(type_name)
        channel_id = self.channel(topic, type_name)
        try:
            data = self._encoder(type_name)(message)
        except (ValueError, TypeError, KeyError, AttributeError, struct.error) as exc:
            raise InputError(f"cannot encode a {type_name} message for {topic}: {exc}") from None
        self._add(channel_id, log_time_ns, data)

    def write_json(
        self,
        topic: str,
        schema_name: str,
        json_schema: Mapping[str, Any],
        obj: object,
        log_time_ns: int,
    ) -> None:
        """Write one JSON message (compact, key-sorted, no NaN), registering the channel.

        Args:
            topic: Topic name.
            schema_name: Name of the JSON schema.
            json_schema: The JSON Schema document.
            obj: The message; numpy arrays and scalars are converted to lists and numbers.
            log_time_ns: Log (and publish) time, integer nanoseconds.

        Raises:
            InputError: ``obj`` is not JSON-encodable or the topic holds another schema.
        """
        self._check_open()
        log_time_ns = _log_time(log_time_ns)
        channel_id = self.json_channel(topic, schema_name, json_schema)
        data = _json_text(obj, f"message for {topic}").encode("utf-8")
        self._add(channel_id, log_time_ns, data)

    def add_metadata(self, name: str, values: Mapping[str, object]) -> None:
        """Write an MCAP metadata record; each value is stored as its JSON text.

        Read it back with :func:`read_metadata` (or ``json.loads`` on each value).

        Args:
            name: Record name, e.g. ``labanrec``.
            values: Keys (strings) and JSON-encodable values.

        Raises:
            InputError: A key is not a string or a value is not JSON-encodable.
        """
        self._check_open()
        encoded: dict[str, str] = {}
        for key, value in values.items():
            if not isinstance(key, str):
                raise InputError(f"metadata {name!r}: key {key!r} is not a string")
            encoded[key] = _json_text(value, f"metadata {name!r} value {key!r}")
        self._writer.add_metadata(name, encoded)

    # ------------------------------------------------------------------ closing

    def finish(self) -> None:
        """Finish the file (summary, indexes, footer), sync it and move it to ``path``.

        Calling it again does nothing.

        Raises:
            OutputExistsError: Without ``force``, ``path`` appeared while recording; the
                recording is then kept in :attr:`temp_path`.
            InputError: Writing or moving the file failed (the temporary file is removed).
            RuntimeError: The writer was aborted.
        """
        if self._state == "finished":
            return
        self._check_open()
        try:
            self._writer.finish()  # type: ignore[no-untyped-call]
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
        except OSError as exc:
            self.abort()
            raise InputError(
                f"cannot write the recording: {exc.strerror}", path=self._path
            ) from None
        self._state = "finished"
        self._publish()
        _fsync_dir(self._folder)

    def _publish(self) -> None:
        """Move the finished temporary file to the output path."""
        kept = f"the recording is kept in {self._temp_path}"
        try:
            if self._force:
                os.replace(self._temp_path, self._path)
                return
            try:
                os.link(self._temp_path, self._path)  # fails if the path exists
            except FileExistsError:
                raise OutputExistsError(
                    f"appeared while recording; {kept}; pass --force to overwrite it",
                    path=self._path,
                ) from None
            except OSError:  # no hard links on this file system
                if self._path.exists():
                    raise OutputExistsError(
                        f"appeared while recording; {kept}; pass --force to overwrite it",
                        path=self._path,
                    ) from None
                os.replace(self._temp_path, self._path)
                return
            os.unlink(self._temp_path)
        except OSError as exc:
            raise InputError(
                f"cannot move the recording into place ({kept}): {exc.strerror}", path=self._path
            ) from None

    def abort(self) -> None:
        """Close and delete the temporary file; nothing is written to ``path``.

        Calling it again, or after :meth:`finish`, does nothing.
        """
        if self._state != "open":
            return
        self._state = "aborted"
        with contextlib.suppress(OSError):
            self._file.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self._temp_path)

    def __enter__(self) -> RecordingWriter:
        """Return the writer itself."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Finish on success or KeyboardInterrupt, abort on any other exception."""
        if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
            self.finish()
        else:
            self.abort()


# ---------------------------------------------------------------------- reading

_READ_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    OSError,
    EOFError,
    struct.error,
    ValueError,
    KeyError,
    IndexError,
    RuntimeError,
    StopIteration,
    MemoryError,
    zstandard.ZstdError,
)


def _read_failure(path: Path, exc: BaseException) -> RecordingFormatError:
    """A one-line RecordingFormatError for an exception raised while reading ``path``."""
    if isinstance(exc, OSError) and exc.strerror:
        return RecordingFormatError(f"cannot read: {exc.strerror}", path=path)
    lines = str(exc).strip().splitlines()
    detail = f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__
    return RecordingFormatError(f"corrupt or truncated MCAP file ({detail})", path=path)


def _with_reader(path: Path | str, action: Callable[[McapReader], T]) -> T:
    """Run ``action`` on an MCAP reader of ``path``, turning read failures into one error."""
    path = Path(path)
    try:
        with open(path, "rb") as stream:
            if stream.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
                raise RecordingFormatError("not an MCAP file (wrong magic bytes)", path=path)
            stream.seek(0)
            return action(make_reader(stream, validate_crcs=True))
    except RecordingFormatError:
        raise
    except _READ_ERRORS as exc:
        raise _read_failure(path, exc) from None


def _summary_of(reader: McapReader, path: Path | str) -> Summary:
    found = reader.get_summary()
    if found is None:
        raise RecordingFormatError(
            "has no summary section (the recording was not finished)", path=path
        )
    return found


def summary(path: Path | str) -> Summary:
    """The summary section of an MCAP file: schemas, channels, statistics, indexes.

    Args:
        path: The recording.

    Returns:
        mcap's :class:`~mcap.summary.Summary`.

    Raises:
        RecordingFormatError: The file is missing, not MCAP, corrupt, or has no summary.
    """
    return _with_reader(path, lambda reader: _summary_of(reader, path))


def read_metadata(path: Path | str) -> dict[str, dict[str, object]]:
    """The metadata records of a recording, with each value JSON-decoded.

    Args:
        path: The recording.

    Returns:
        Record name -> key -> value. If several records share a name, the last one wins.

    Raises:
        RecordingFormatError: The file is unreadable or a value is not JSON text.
    """
    records: list[Metadata] = _with_reader(path, lambda reader: list(reader.iter_metadata()))
    result: dict[str, dict[str, object]] = {}
    for record in records:
        values: dict[str, object] = {}
        for key, text in record.metadata.items():
            try:
                values[key] = json.loads(text)
            except ValueError:
                raise RecordingFormatError(
                    f"metadata {record.name!r} value {key!r} is not JSON text", path=path
                ) from None
        result[record.name] = values
    return result


def _schema_name(found: Summary, channel: Channel) -> str:
    schema: Schema | None = found.schemas.get(channel.schema_id)
    return "" if schema is None else schema.name


def _is_joint_state(type_name: str) -> bool:
    return type_name in (JOINT_STATE_TYPE, "sensor_msgs/JointState")


def _joint_state_payloads(
    reader: McapReader, path: Path | str, topic: str
) -> tuple[list[int], list[bytes]]:
    found = _summary_of(reader, path)
    channels = [c for c in found.channels.values() if c.topic == topic]
    if not channels:
        existing = sorted(
            {c.topic for c in found.channels.values() if _is_joint_state(_schema_name(found, c))}
        )
        raise RecordingFormatError(
            f"no channel {topic!r}; JointState channels: {', '.join(existing) or '(none)'}",
            path=path,
        )
    for channel in channels:
        type_name = _schema_name(found, channel)
        if not _is_joint_state(type_name):
            raise RecordingFormatError(
                f"channel {topic!r} has type {type_name or '(no schema)'!r}, "
                f"not {JOINT_STATE_TYPE}",
                path=path,
            )
        if channel.message_encoding != CDR_MESSAGE_ENCODING:
            raise RecordingFormatError(
                f"channel {topic!r} has message encoding {channel.message_encoding!r}, not cdr",
                path=path,
            )
    log_times: list[int] = []
    payloads: list[bytes] = []
    for _schema, _channel, message in reader.iter_messages(topics=[topic], log_time_order=False):
        log_times.append(message.log_time)
        payloads.append(message.data)
    return log_times, payloads


def read_joint_states(
    path: Path | str, topic: str = "/joint_states"
) -> tuple[Int64Array, JointStateBatch]:
    """Read and decode the JointState messages of one channel, in log-time order.

    Args:
        path: The recording.
        topic: The JointState topic.

    Returns:
        The log times (N,), int64 nanoseconds, and the decoded messages.

    Raises:
        RecordingFormatError: The file is unreadable, the topic is missing or not a CDR
            JointState channel, or a message is malformed.
    """
    log_times, payloads = _with_reader(
        path, lambda reader: _joint_state_payloads(reader, path, topic)
    )
    try:
        times = np.array(log_times, dtype=np.int64)
    except OverflowError:
        raise RecordingFormatError(f"{topic}: a log time exceeds 2**63 ns", path=path) from None
    order = np.argsort(times, kind="stable")
    if np.any(order != np.arange(order.shape[0])):
        times = times[order]
        payloads = [payloads[i] for i in order.tolist()]
    try:
        batch = cdr.decode_joint_states(payloads)
    except RecordingFormatError as exc:
        raise RecordingFormatError(f"{topic}: {exc.message}", path=path) from None
    times.setflags(write=False)
    return times, batch
