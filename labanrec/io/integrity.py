"""A file's own section checksums: the MCAP data section's and summary section's CRC-32.

A chunk's CRC covers the messages inside it (:mod:`labanrec.io.channel_reader` checks it
on every chunk it reads). The records outside chunks (labanrec's metadata above all: the
expression, the waypoints, the settings; attachments, and schemas and channels written
between chunks) are covered only by the ``DataEnd`` record's ``data_section_crc`` (a
CRC-32 of every byte from the file's start to the ``DataEnd`` record); the summary (the
chunk indexes, the statistics, the channels the readers take from it) only by the
footer's ``summary_crc`` (every byte from the summary's start to that field). Without
these checks a changed digit in a metadata value would be read as the take's own.

:func:`section_crcs` reads the file once, in blocks, and gives each stored CRC (a zero
means the writer wrote none, which the MCAP spec allows: rosbag2's writer does not) with
the one computed; :func:`check_section_crcs` raises on the first that fails. ``doctor``
reports both; every read of a file's summary checks the summary's
(:func:`labanrec.io.mcapfile.summary`, before it is parsed), every read of its metadata the
data section's (:func:`labanrec.io.mcapfile.read_metadata`).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

from labanrec.errors import RecordingFormatError

MAGIC_BYTES = 8
"""``\\x89MCAP0\\r\\n`` at both ends."""
FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
"""The footer record: opcode, length, summary_start, summary_offset_start, summary_crc."""
DATA_END_BYTES = 1 + 8 + 4
"""The DataEnd record: opcode, length (4), data_section_crc."""
BLOCK_BYTES = 1 << 20
_OP_FOOTER = 0x02
_OP_DATA_END = 0x0F


@dataclass(frozen=True)
class SectionCrc:
    """One section's stored CRC-32 and the one computed over its bytes.

    Attributes:
        section: ``"data"`` or ``"summary"``.
        start: The section's first byte in the file.
        end: One past the last byte the CRC covers.
        stored: The CRC the writer stored.
        computed: The CRC of those bytes now.
    """

    section: str
    start: int
    end: int
    stored: int
    computed: int

    @property
    def ok(self) -> bool:
        return self.stored == self.computed

    def problem(self) -> str:
        """One line saying what a failed CRC means for the file."""
        what = (
            "a record outside the chunks (its metadata, an attachment, a schema or channel) "
            "or a chunk's header was changed: compare them with the original (labanrec "
            "recover keeps the chunks' messages and copies those records as they are)"
            if self.section == "data"
            else "its indexes, channels and statistics cannot be trusted; try labanrec recover"
        )
        return (
            f"the {self.section} section is damaged (its CRC {self.computed:#010x}, "
            f"stored {self.stored:#010x}): {what}"
        )


def _footer(path: Path) -> tuple[int, int, int, int] | None:
    """(size, footer offset, summary start, summary CRC) of a finished file's footer, or
    None (too short, or its footer record missing: the readers say so)."""
    size = path.stat().st_size
    if size < 2 * MAGIC_BYTES + FOOTER_BYTES + DATA_END_BYTES:
        return None
    footer_at = size - MAGIC_BYTES - FOOTER_BYTES
    with open(path, "rb") as stream:
        stream.seek(footer_at)
        footer = stream.read(FOOTER_BYTES)
    if footer[0] != _OP_FOOTER:
        return None
    summary_start, _offsets, summary_crc = struct.unpack_from("<QQI", footer, 9)
    return size, footer_at, summary_start, summary_crc


def _data_end(path: Path, at: int) -> tuple[int, int, int]:
    """(opcode, length, data section CRC) of the record at ``at``, read as a DataEnd."""
    with open(path, "rb") as stream:
        stream.seek(at)
        opcode, length, crc = struct.unpack("<BQI", stream.read(DATA_END_BYTES))
    return opcode, length, crc


def _spans(path: Path) -> list[tuple[str, int, int, int]]:
    """(section, start, end, stored CRC) of each section whose CRC the file stores."""
    found = _footer(path)
    if found is None:
        return []
    size, footer_at, summary_start, summary_crc = found
    crc_field = size - MAGIC_BYTES - 4
    spans = []
    if summary_start and summary_crc and MAGIC_BYTES <= summary_start <= crc_field:
        spans.append(("summary", summary_start, crc_field, summary_crc))
    data_end_at = (summary_start or footer_at) - DATA_END_BYTES
    if MAGIC_BYTES <= data_end_at <= footer_at - DATA_END_BYTES:
        opcode, length, data_crc = _data_end(path, data_end_at)
        if opcode == _OP_DATA_END and length == 4 and data_crc:
            spans.append(("data", 0, data_end_at, data_crc))
    return spans


def footer_problems(path: Path) -> list[str]:
    """What a finished file's footer and DataEnd record say that the readers would not:
    a footer naming no summary section (or one outside the file), where the stages then
    refuse the file as unfinished, and no readable DataEnd record where the data section
    ends, so its CRC cannot be checked (``doctor`` had called both clean)."""
    found = _footer(path)
    if found is None:
        return []
    size, footer_at, summary_start, _crc = found
    if summary_start == 0:  # (where its DataEnd lies is then unknown)
        return ["the footer names no summary section: the stages refuse the file as "
                "unfinished (labanrec recover writes it with one)"]  # fmt: skip
    if not MAGIC_BYTES + DATA_END_BYTES <= summary_start <= footer_at:
        return [f"the footer's summary start ({summary_start}) lies outside the file's {size} "
                "bytes (labanrec recover writes it again)"]  # fmt: skip
    opcode, length, _data_crc = _data_end(path, summary_start - DATA_END_BYTES)
    if opcode != _OP_DATA_END or length != 4:
        return ["no DataEnd record where the data section ends: its CRC cannot be checked"]
    return []


SECTIONS = ("data", "summary")


def section_crcs(path: str | Path, sections: tuple[str, ...] = SECTIONS) -> list[SectionCrc]:
    """Each of ``sections`` whose CRC the file stores, with the CRC of its bytes now (one
    read of the file from the first section's start).

    A file without a footer, or whose writer stored no CRC, gives an empty list.

    Raises:
        OSError: the file cannot be read.
    """
    path = Path(path)
    spans = [span for span in _spans(path) if span[0] in sections]
    found = {name: 0 for name, *_ in spans}
    end = max((stop for _name, _start, stop, _crc in spans), default=0)
    with open(path, "rb") as stream:
        at = min((start for _name, start, _stop, _crc in spans), default=0)
        stream.seek(at)
        while at < end:
            block = memoryview(stream.read(min(BLOCK_BYTES, end - at)))
            if not block:
                break
            for name, start, stop, _crc in spans:
                lo, hi = max(start, at) - at, min(stop, at + len(block)) - at
                if lo < hi:
                    found[name] = zlib.crc32(block[lo:hi], found[name])
            at += len(block)
    return [SectionCrc(name, start, stop, crc, found[name]) for name, start, stop, crc in spans]


def check_section_crcs(path: str | Path, sections: tuple[str, ...] = SECTIONS) -> None:
    """Raise if the CRC the file stores of one of ``sections`` does not match its bytes.

    Raises:
        RecordingFormatError: naming the section and what its damage means.
    """
    try:
        crcs = section_crcs(path, sections)
    except OSError as exc:
        raise RecordingFormatError(f"cannot read the file: {exc.strerror or exc}",
                                   path=Path(path)) from None  # fmt: skip
    for crc in crcs:
        if not crc.ok:
            raise RecordingFormatError(crc.problem(), path=Path(path))
