"""``labanrec demo``: the main job on the embedded default (simulation, a local folder).

For now it records the paper's six expressions into a folder, reads each file back and
checks it against the teaching protocol and the limits (:mod:`labanrec.checks`), and
prints one summary table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import click

from labanrec.checks import TeachingReport, check_recording
from labanrec.errors import InputError, OutputExistsError
from labanrec.expressions import BUILTIN_EXPRESSIONS
from labanrec.record import RecordConfig, RecordResult, record


@dataclass(frozen=True)
class DemoRow:
    """One expression of the demo: what was recorded and what the checks measured."""

    name: str
    result: RecordResult
    report: TeachingReport


def record_all(
    output_dir: Path,
    *,
    seed: int = 0,
    rate_hz: int = 1000,
    force: bool = False,
    progress: bool = True,
) -> list[RecordResult]:
    """Record the six expressions into ``output_dir`` (``labanrec record all``).

    Raises:
        OutputExistsError: a file exists and ``force`` is False (checked before any work).
    """
    output_dir = Path(output_dir)
    if output_dir.exists() and not output_dir.is_dir():
        raise InputError("exists and is not a folder", path=output_dir)
    targets = {name: output_dir / f"{name}.mcap" for name in BUILTIN_EXPRESSIONS}
    if not force:
        for path in targets.values():
            if path.exists():
                raise OutputExistsError(
                    "exists (use --force to overwrite, or -o for another folder)", path=path
                )
    configs = [
        RecordConfig(e, targets[name], seed=seed, rate_hz=rate_hz, force=force)
        for name, e in BUILTIN_EXPRESSIONS.items()
    ]
    output_dir.mkdir(parents=True, exist_ok=True)
    results = []
    for config in configs:
        if progress:
            click.echo(f"recording {config.expression.name} ...", err=True)
        results.append(record(config))
    return results


def run_demo(
    output_dir: Path, *, seed: int = 0, force: bool = False, progress: bool = True
) -> list[DemoRow]:
    """Record and check the six expressions into ``output_dir``.

    Raises:
        OutputExistsError: a file exists and ``force`` is False (checked before any work).
    """
    results = record_all(output_dir, seed=seed, force=force, progress=progress)
    rows = [DemoRow(r.path.stem, r, check_recording(r.path)) for r in results]
    return rows


def format_demo(rows: list[DemoRow]) -> str:
    """The demo's summary table."""
    header = (
        f"{'expression':<21} {'time s':>6} {'msgs':>6} {'rtf':>5} "
        f"{'waypoint err mm (A B C A)':>26} {'j7 deg':>6} {'|v|/max':>7} {'check':>6}"
    )
    lines = [header, "-" * len(header)]
    for row in rows:
        r, rep = row.result, row.report
        errors = " ".join(f"{e * 1000:5.1f}" for e in rep.waypoint_errors_m)
        lines.append(
            f"{row.name:<21} {r.duration_s:6.2f} {r.messages:6d} {r.real_time_factor:5.0f} "
            f"{errors:>26} {rep.j7_range_deg:6.3f} {rep.velocity_ratio:7.2f} "
            f"{'ok' if not rep.violations else 'FAIL':>6}"
        )
        lines.extend(f"    ! {v}" for v in rep.violations)
    if rows:
        folder = rows[0].result.path.parent
        lines.append("")
        lines.append(f"files in {folder}/ ; inspect one with: labanrec info {rows[0].result.path}")
    return "\n".join(lines)
