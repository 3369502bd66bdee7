"""``labanrec recover``: salvage every complete message of a damaged or unfinished MCAP.

A recording killed mid-take (SIGKILL, a power loss) leaves its temporary file
(``.<name>.<random>.tmp``) with every chunk flushed so far but no summary; a damaged
file may be truncated or hold a corrupt chunk. :func:`recover` reads the records in
order (mcap's stream reader), keeps every schema, channel, metadata and attachment
record, decompresses each chunk and keeps its messages when the chunk is whole (its
CRC, when present, is checked), skips a corrupt chunk and goes on, and stops at the first
record it cannot read. The messages are written, in order, to a new, valid file; the
report says what was saved and what was lost, per channel, with time ranges.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk, get_chunk_data_stream

from labanrec.errors import InputError, NotMcapError
from labanrec.io.channel_reader import MAGIC, chunk_messages
from labanrec.io.integrity import section_crcs
from labanrec.io.mcapfile import RecordingWriter, check_derived_output

MAX_RECORD_BYTES = 1 << 31
"""A record claiming more than this is corrupt (and where reading stops)."""


@dataclass(frozen=True)
class LostChunk:
    """A chunk whose CRC or compression failed (its messages are skipped)."""

    start_ns: int
    end_ns: int
    why: str


@dataclass(frozen=True)
class ReadStopped:
    """The first record that could not be read; nothing after it is read."""

    offset: int
    why: str


class _SalvageReader(StreamReader):
    """mcap's stream reader, its MessageIndex records checked for shape and skipped.

    Neither ``recover`` (which writes new indexes) nor ``doctor`` reads them, and mcap's
    reader parses their entries one by one in Python (a third of a doctor's time on the
    shipped recordings). A MessageIndex record whose entries do not fit it stops reading
    there, as another unreadable record does. It overrides ``StreamReader._read_record``
    and reads its ``_stream`` (mcap 1.x); :func:`stream_reader` falls back to mcap's own
    reader where those are not there.
    """

    def _read_record(self, opcode: int, length: int) -> Any:
        if opcode != Opcode.MESSAGE_INDEX:
            return super()._read_record(opcode, length)
        body = self._stream.read(length)
        (entry_bytes,) = struct.unpack_from("<I", body, 2) if length >= 6 else (-1,)
        if entry_bytes < 0 or entry_bytes % 16 or 6 + entry_bytes > length:
            raise McapError(f"a message index record of {length} bytes holds no whole entries")
        return None


def stream_reader(stream: BinaryIO) -> StreamReader:
    """The reader :func:`salvage_records` reads with: :class:`_SalvageReader`, or mcap's
    own ``StreamReader`` where the internals it relies on are not there."""
    # validate_crcs=False: with emit_chunks, mcap's reader would check only the data
    # section's CRC, and raise at DataEnd after every record was read (doctor then saw
    # no summary); chunk_contents checks each chunk's CRC, labanrec.io.integrity the
    # sections'.
    options: dict[str, Any] = {"emit_chunks": True, "validate_crcs": False,
                               "record_size_limit": MAX_RECORD_BYTES}  # fmt: skip
    reader = _SalvageReader(stream, **options)
    if callable(getattr(StreamReader, "_read_record", None)) and hasattr(reader, "_stream"):
        return reader
    return StreamReader(stream, **options)


def salvage_records(stream: BinaryIO) -> Iterator[Any]:
    """Every record of an MCAP stream that can be read, in file order, never raising.

    Top-level records are yielded as they are; a whole chunk is yielded (the Chunk record
    itself) followed by its records; a corrupt chunk yields a :class:`LostChunk` and
    reading goes on; the first unreadable record yields a :class:`ReadStopped` and ends.
    Shared by :func:`recover` and ``labanrec doctor``.
    """

    records = stream_reader(stream).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except Exception as exc:  # whatever the damage, stop here; what came before stands
            yield ReadStopped(stream.tell(), describe_read_error(exc))
            return
        if not isinstance(record, Chunk):
            yield record
            continue
        try:
            inner = chunk_contents(record)
        except Exception as exc:  # a corrupt chunk: skip it, the next may be whole
            yield LostChunk(record.message_start_time, record.message_end_time,
                            type(exc).__name__)  # fmt: skip
            continue
        yield record
        yield from inner


def chunk_contents(chunk: Chunk) -> list[Any]:
    """The records of a chunk, as mcap's ``breakup_chunk(chunk, validate_crc=True)`` gives
    them (it raises on a damaged chunk). A chunk of message records only, the way labanrec
    and most writers chunk, is split by :func:`~labanrec.io.channel_reader.chunk_messages`
    (numpy over the record headers: with the decompression, 1.7x faster than
    ``breakup_chunk`` on the shipped recordings); any
    other chunk (channels or schemas inside, unknown records, a malformed record) goes
    through ``breakup_chunk``, which reads it or raises."""
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    data = stream.read(size)
    found = chunk_messages(data, only_messages=True)
    if found is None:
        return breakup_chunk(chunk, validate_crc=True)
    fields, starts, ends = found
    rows = zip(fields.tolist(), starts.tolist(), ends.tolist(), strict=True)
    return [
        Message(channel_id=c, sequence=s, log_time=t, publish_time=p, data=data[a:b])
        for (c, s, t, p), a, b in rows
    ]


@dataclass
class ChannelReport:
    """What was saved of one channel."""

    topic: str
    saved: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    expected: int | None = None

    @property
    def lost(self) -> int | None:
        return None if self.expected is None else max(self.expected - self.saved, 0)

    @property
    def extra(self) -> int:
        """Messages saved beyond the count the source's statistics give (a chunk written
        twice, or another file's chunks)."""
        return 0 if self.expected is None else max(self.saved - self.expected, 0)


@dataclass
class RecoveryReport:
    """What :func:`recover` saved and lost.

    Attributes:
        source: The damaged file.
        output: The recovered file.
        channels: Per channel: messages saved, their time range, and (when the source's
            summary says how many there were) how many were lost.
        chunks_saved: Chunks whose messages were kept.
        chunks_lost: (start_ns, end_ns, why) of each chunk skipped.
        stopped: Why reading stopped before the end of the file ("" when it did not).
        metadata: Metadata records saved.
        damaged: What the source's section CRCs say is damaged
            (:mod:`labanrec.io.integrity`): a failed data section CRC means a record outside
            the chunks (a metadata value) may have changed, and was copied as it is.
    """

    source: Path
    output: Path
    channels: dict[int, ChannelReport] = field(default_factory=dict)
    chunks_saved: int = 0
    chunks_lost: list[tuple[int, int, str]] = field(default_factory=list)
    stopped: str = ""
    metadata: int = 0
    damaged: list[str] = field(default_factory=list)

    @property
    def saved(self) -> int:
        return sum(c.saved for c in self.channels.values())

    @property
    def complete(self) -> bool:
        # every message the statistics count, and no more (a chunk cut out, or one written
        # twice, had been "complete", exit 0)
        counted = all(not c.lost and not c.extra for c in self.channels.values())
        return not self.stopped and not self.chunks_lost and not self.damaged and counted

    def as_dict(self) -> dict[str, object]:
        return {
            "source": str(self.source),
            "output": str(self.output),
            "saved_messages": self.saved,
            "channels": [
                {
                    "topic": c.topic,
                    "saved": c.saved,
                    "lost": c.lost,
                    "extra": c.extra,
                    "first_s": None if c.first_ns is None else c.first_ns / 1e9,
                    "last_s": None if c.last_ns is None else c.last_ns / 1e9,
                }
                for c in self.channels.values()
            ],
            "chunks_saved": self.chunks_saved,
            "chunks_lost": [
                {"start_s": a / 1e9, "end_s": b / 1e9, "why": why} for a, b, why in self.chunks_lost
            ],
            "stopped": self.stopped,
            "metadata_records": self.metadata,
            "damaged": list(self.damaged),
        }


def _summary_of(path: Path) -> Any:
    """The source's summary section as the footer finds it, or None (a damaged file)."""
    try:
        with open(path, "rb") as stream:
            return make_reader(stream).get_summary()
    except Exception:  # a damaged file: no summary to trust
        return None


def recover(source: str | Path, output: str | Path, *, force: bool = False) -> RecoveryReport:
    """Salvage ``source`` into ``output`` (a valid MCAP), reporting what was saved.

    Raises:
        InputError: no such file, or ``output`` exists without ``force``.
        NotMcapError: not an MCAP file at all (wrong magic).
    """

    source, output = Path(source), Path(output)
    if not source.exists():
        raise InputError("no such file", path=source)
    with open(source, "rb") as stream:
        if stream.read(len(MAGIC)) != MAGIC:
            raise NotMcapError("not an MCAP file (wrong magic bytes)", path=source)
    check_derived_output(source, output, force=force)
    summary = _summary_of(source)
    expected: dict[int, int] = {}
    if summary is not None and summary.statistics is not None:
        expected = {int(k): int(v) for k, v in summary.statistics.channel_message_counts.items()}
    report = RecoveryReport(source, output)
    report.damaged = [
        f"its data section fails its CRC ({crc.computed:#010x}, stored {crc.stored:#010x}): "
        "a record outside the chunks (metadata, attachment, schema, channel) may have "
        "changed, and was copied as it is: check it against the original"
        for crc in section_crcs(source)
        if not crc.ok and crc.section == "data"
    ]
    # The summary's schemas and channels first: a writer that puts them all in the first
    # chunk, corrupt, had left every message of the whole chunks on an unknown channel.
    schemas: dict[int, Any] = dict(summary.schemas) if summary is not None else {}
    written: dict[int, int] = {}
    pending: dict[int, Any] = dict(summary.channels) if summary is not None else {}
    statistics: Statistics | None = None  # the first one read on the way
    with RecordingWriter(output, force=force) as writer, open(source, "rb") as stream:

        def channel_id(channel: Any) -> int | None:
            if channel.id not in written:
                schema = schemas.get(channel.schema_id)
                if channel.schema_id and schema is None:
                    return None
                written[channel.id] = writer.raw_channel(
                    channel.topic, channel.message_encoding,
                    schema.name if schema else "", schema.encoding if schema else "",
                    bytes(schema.data) if schema else b"", channel.metadata,
                )  # fmt: skip
                report.channels[channel.id] = ChannelReport(
                    channel.topic, expected=expected.get(channel.id)
                )
            return written[channel.id]

        def keep(message: Any) -> None:
            channel = pending.get(message.channel_id)
            target = None if channel is None else channel_id(channel)
            if target is None:
                return
            writer.add_raw(target, message.log_time, message.publish_time, message.sequence,
                           bytes(message.data))  # fmt: skip
            entry = report.channels[message.channel_id]
            entry.saved += 1
            entry.first_ns = (
                message.log_time
                if entry.first_ns is None
                else min(entry.first_ns, message.log_time)
            )
            entry.last_ns = (
                message.log_time if entry.last_ns is None else max(entry.last_ns, message.log_time)
            )

        for record in salvage_records(stream):
            if isinstance(record, ReadStopped):
                report.stopped = record.why
            elif isinstance(record, LostChunk):
                report.chunks_lost.append((record.start_ns, record.end_ns, record.why))
            elif isinstance(record, Chunk):
                report.chunks_saved += 1
            elif isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                pending.setdefault(record.id, record)
            elif isinstance(record, Message):
                keep(record)
            elif isinstance(record, Metadata):
                writer.add_raw_metadata(record.name, record.metadata)
                report.metadata += 1
            elif isinstance(record, Attachment):
                writer.add_attachment(record.name, record.media_type, bytes(record.data),
                                      record.log_time, record.create_time)  # fmt: skip
            elif isinstance(record, Statistics) and statistics is None:
                statistics = record
        read_to = stream.tell()
        after = stream.seek(0, 2) - read_to if not report.stopped else 0
    if after > len(MAGIC):  # another file appended, unread (it had been said nowhere)
        report.stopped = (f"{after} bytes after the file's footer are not read (another "
                          "recording appended?)")  # fmt: skip
    if not expected and statistics is not None:  # what the footer's summary would have given
        for cid, count in statistics.channel_message_counts.items():
            if cid not in report.channels and cid in pending:
                report.channels[cid] = ChannelReport(pending[cid].topic)
            if cid in report.channels:
                report.channels[cid].expected = int(count)
    for cid, count in expected.items():  # a channel of which nothing was saved: named
        if cid not in report.channels and cid in pending:
            report.channels[cid] = ChannelReport(pending[cid].topic, expected=count)
    return report


def describe_read_error(exc: BaseException) -> str:
    """One line for a record the stream reader could not read."""
    text = str(exc).strip()
    first = text.splitlines()[0] if text else "the file ends mid-record"
    return f"{type(exc).__name__}: {first}"[:200]


def format_report(report: RecoveryReport) -> str:
    """A readable account of a recovery."""
    lines = [f"recovered {report.saved} messages from {report.source} into {report.output}"]
    for c in report.channels.values():
        span = (
            f"{c.first_ns / 1e9:.3f} .. {c.last_ns / 1e9:.3f} s"
            if c.first_ns is not None and c.last_ns is not None
            else "-"
        )
        lost = "" if c.lost is None else f", lost {c.lost}"
        if c.extra:  # more than the statistics count: a chunk read twice
            lost += f", {c.extra} more than the source's statistics count"
        lines.append(f"  {c.topic:<24} saved {c.saved:>7}{lost}  ({span})")
    lines.append(f"  chunks: {report.chunks_saved} saved, {len(report.chunks_lost)} lost")
    for a, b, why in report.chunks_lost:
        lines.append(f"    lost chunk {a / 1e9:.3f} .. {b / 1e9:.3f} s ({why})")
    if report.stopped:
        lines.append(f"  reading stopped: {report.stopped}")
    lines.append(f"  metadata records: {report.metadata}")
    lines.extend(f"  source damaged: {why}" for why in report.damaged)
    return "\n".join(lines)
