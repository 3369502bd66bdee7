"""Reading a recording's joints: the one checked reader vs mcap's own reader.

Reads ``/joint_states`` of a recording (default ``recordings/shy.mcap``, 14 344 messages)
with :func:`labanrec.io.trajectory.load_trajectory` and
:func:`labanrec.io.mcapfile.read_joint_states` (both through
:mod:`labanrec.io.channel_reader`: indexed, chunk CRCs and message indexes checked), and
with mcap's reader (``validate_crcs=True``) iterating the same messages and
``labanrec.io.cdr`` decoding them, as ``read_joint_states`` did before it shared the
reader. Also times the CRC-32 of every decompressed chunk alone: what checking the CRCs
costs. Prints the best CPU time of each.

Run with ``python benchmarks/bench_read.py [FILE] [--repeats R]``.

``python benchmarks/bench_read.py --against COMMIT [--repeats R] [NAME ...]`` times
``load_trajectory`` and ``read_recording`` on the named shipped recordings (default happy
and arc-like-hesitant) with labanrec as it was at COMMIT (``git archive`` of its
``labanrec/`` into a temporary folder) and with this tree, in two worker processes, one
call at a time alternating between them; prints the best CPU time of R of each.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import zlib
from collections.abc import Callable
from pathlib import Path

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk

from labanrec.io import cdr, mcapfile
from labanrec.io.trajectory import load_trajectory

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.baseline import package_at  # noqa: E402


def _best_cpu_s(run: Callable[[], object], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        run()
        best = min(best, time.process_time() - start)
    return best


def _mcap_reader(path: Path) -> None:
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        payloads = [m.data for _, _, m in reader.iter_messages(topics=["/joint_states"])]
    cdr.decode_joint_states(payloads)


def _decompressed_chunks(path: Path) -> list[bytes]:
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None
        out = []
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(stream))
            out.append(zstandard.ZstdDecompressor().decompress(chunk.data))
    return out


WORKER = """
import sys, time
import labanrec
print(labanrec.__file__, flush=True)
from labanrec.io.recording import read_recording
from labanrec.io.trajectory import load_trajectory
calls = {"load_trajectory": load_trajectory, "read_recording": read_recording}
for line in sys.stdin:
    name, path = line.split()
    start = time.process_time()
    calls[name](path)
    print(time.process_time() - start, flush=True)
"""


class _Worker:
    """A Python process importing labanrec from ``tree``, timing one call per request."""

    def __init__(self, tree: Path) -> None:
        env = dict(os.environ, PYTHONPATH=str(tree))
        self.process = subprocess.Popen([sys.executable, "-c", WORKER], env=env, cwd=tree,
                                        text=True, stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE)  # fmt: skip
        assert self.process.stdout is not None
        self.package = self.process.stdout.readline().strip()

    def cpu_s(self, call: str, path: Path) -> float:
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(f"{call} {path}\n")
        self.process.stdin.flush()
        return float(self.process.stdout.readline())

    def close(self) -> None:
        assert self.process.stdin is not None
        self.process.stdin.close()
        self.process.wait()


def against(commit: str, names: list[str], repeats: int) -> None:
    """The before/after table of ``load_trajectory`` and ``read_recording``."""
    calls = ("load_trajectory", "read_recording")
    with tempfile.TemporaryDirectory() as folder:
        package_at(commit, Path(folder))
        workers = {"before": _Worker(Path(folder)), "after": _Worker(ROOT)}
        cases = [(call, ROOT / "recordings" / f"{name}.mcap") for name in names for call in calls]
        best = {(w, c): float("inf") for w in workers for c in cases}
        for case in cases:  # a first call of each, untimed (imports, caches)
            for worker in workers.values():
                worker.cpu_s(*case)
        for _ in range(repeats):
            for case in cases:
                for key, worker in workers.items():
                    best[key, case] = min(best[key, case], worker.cpu_s(*case))
        for worker in workers.values():
            worker.close()
        packages = {key: worker.package for key, worker in workers.items()}
    print(f"best CPU time of {repeats}, before = {commit}, alternated call by call")
    print(f"before: {packages['before']}; after: {packages['after']}")
    print("| recording | call | before ms | after ms | after / before |")
    print("|---|---|---:|---:|---:|")
    for call, path in cases:
        before, after = best["before", (call, path)], best["after", (call, path)]
        print(f"| {path.stem} | `{call}` | {before * 1000:.1f} | {after * 1000:.1f} "
              f"| {after / before:.2f} |")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("file", nargs="*", default=[])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--against", metavar="COMMIT")
    args = parser.parse_args()
    if args.against:
        against(args.against, args.file or ["happy", "arc-like-hesitant"], args.repeats)
        return
    path = Path(args.file[0]) if args.file else ROOT / "recordings" / "shy.mcap"
    messages = len(load_trajectory(path).time_s)
    chunks = _decompressed_chunks(path)
    rows = [
        ("load_trajectory", lambda: load_trajectory(path)),
        ("read_joint_states", lambda: mcapfile.read_joint_states(path)),
        ("mcap reader (validate_crcs) + cdr decode", lambda: _mcap_reader(path)),
        (f"CRC-32 alone ({len(chunks)} chunks)", lambda: [zlib.crc32(c) for c in chunks]),
    ]
    print(f"{path.name}: {messages} JointState messages, best CPU time of {args.repeats}")
    print("| read | ms |")
    print("|---|---:|")
    for name, run in rows:
        print(f"| {name} | {_best_cpu_s(run, args.repeats) * 1000:.1f} |")


if __name__ == "__main__":
    main()
