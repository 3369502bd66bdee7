"""Reading a file record by record for ``doctor`` and ``recover`` (``salvage_records``):
a chunk's records are exactly those mcap's ``breakup_chunk`` gives (and fail where it
fails); message index records are skipped, but one that does not fit stops the reading."""

from __future__ import annotations

import dataclasses
import io
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zstandard
from mcap.records import Chunk
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import Writer

from labanrec.io.doctor import doctor
from labanrec.io.mcapfile import summary
from labanrec.io.recover import ReadStopped, chunk_contents, salvage_records, stream_reader
from tests.conftest import RECORDINGS


def _chunks(data: bytes) -> list[Chunk]:
    reader = StreamReader(io.BytesIO(data), emit_chunks=True)
    return [r for r in reader.records if isinstance(r, Chunk)]


def _mixed_file() -> bytes:
    """mcap's own writer: schemas and channels inside the chunks, messages of two
    channels interleaved, payloads of several lengths."""
    out = io.BytesIO()
    writer = Writer(out, chunk_size=700)
    writer.start(profile="ros2", library="test")
    schema = writer.register_schema("s", "ros2msg", b"x")
    channels = [writer.register_channel(f"/c{k}", "cdr", schema) for k in range(2)]
    for i in range(60):
        writer.add_message(channels[i % 2], log_time=1000 - i, publish_time=i, sequence=i,
                           data=bytes(range(i % 7 + 1)))  # fmt: skip
        if i == 30:
            channels.append(writer.register_channel("/late", "cdr", schema))
    writer.finish()
    return out.getvalue()


@pytest.mark.parametrize("source", ["shipped", "mixed"])
def test_the_records_mcap_gives(source: str) -> None:
    data = (RECORDINGS / "happy.mcap").read_bytes() if source == "shipped" else _mixed_file()
    chunks = _chunks(data)
    assert len(chunks) > 3
    for chunk in chunks:
        assert chunk_contents(chunk) == breakup_chunk(chunk, validate_crc=True)


def _outcome(read: Callable[[Chunk], list[Any]], chunk: Chunk) -> object:
    try:
        return read(chunk)
    except Exception as exc:  # what it raises is the outcome compared
        return type(exc)


@pytest.mark.parametrize("crc", [True, False], ids=["crc", "no crc"])
@pytest.mark.parametrize("flip", [1, 12, 40, 900])
def test_a_damaged_chunk_reads_as_mcaps_does(crc: bool, flip: int) -> None:
    """A flipped bit (a record's length or opcode, a header field, a payload): with a CRC,
    both fail; without one, both give the same records or fail the same way."""
    chunk = _chunks((RECORDINGS / "happy.mcap").read_bytes())[2]
    records = bytearray(zstandard.decompress(chunk.data, chunk.uncompressed_size))
    records[flip] ^= 0x10
    damaged = dataclasses.replace(
        chunk,
        data=zstandard.compress(bytes(records)),
        uncompressed_crc=chunk.uncompressed_crc if crc else 0,
    )
    theirs = _outcome(lambda c: breakup_chunk(c, validate_crc=True), damaged)
    assert _outcome(chunk_contents, damaged) == theirs
    assert not crc or isinstance(theirs, type)


def test_a_message_index_that_does_not_fit_stops_the_reading(tmp_path: Path) -> None:
    """The MessageIndex records are skipped, not trusted: one whose entries overrun it is
    an unreadable record (doctor names it), as mcap's reader would fail on it."""
    source = RECORDINGS / "happy.mcap"
    data = bytearray(source.read_bytes())
    offset = min(summary(source).chunk_indexes[1].message_index_offsets.values())
    data[offset + 11 : offset + 15] = struct.pack("<I", 16 * 10**6)  # entry bytes
    damaged = tmp_path / "index.mcap"
    damaged.write_bytes(bytes(data))
    problems = doctor(damaged).problems
    assert any(p.startswith("unreadable record after byte") and "message index" in p
               for p in problems), problems  # fmt: skip
    with open(damaged, "rb") as stream:
        stopped = [r for r in salvage_records(stream) if isinstance(r, ReadStopped)]
    assert len(stopped) == 1


def test_the_installed_mcap_gets_the_index_skipping_reader() -> None:
    """With this mcap, the reader is labanrec's (its fallback, mcap's own, would be slower,
    not wrong)."""
    reader = stream_reader(io.BytesIO(b""))
    assert isinstance(reader, StreamReader) and type(reader) is not StreamReader
