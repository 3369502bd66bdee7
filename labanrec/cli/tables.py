"""Markdown tables of the expressions and the teaching numbers, for the README.

The README embeds these tables between marker comments; a test checks that they match
the code, so the documentation cannot drift from what the tool does.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable

from labanrec.laban.expressions import BUILTIN_EXPRESSIONS
from labanrec.laban.thresholds import DEFAULT_THRESHOLDS, THRESHOLD_SOURCES, Thresholds
from labanrec.sim.teaching import TEACHING_TABLE, TeachingTable


def expression_table_markdown() -> str:
    """The six expressions: Effort, Shape and the waypoints' line parameters."""
    rows = [
        "| expression | Time | Flow | Space | Weight | Shape Form | Quality / Directional "
        "| u on A, B, C |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in BUILTIN_EXPRESSIONS.values():
        quality = (
            f"{e.shape.quality.title}, {e.shape.directional.title}"
            if e.shape.quality is not None and e.shape.directional is not None
            else "—"
        )
        params = ", ".join(f"{u:.2f}" for u in e.line_params)
        rows.append(
            f"| {e.title} | {e.effort.time.title} | {e.effort.flow.title} | "
            f"{e.effort.space.title} | {e.effort.weight.title} | {e.shape.form.title} | "
            f"{quality} | {params} |"
        )
    return "\n".join(rows)


_TEACHING_DOC = {
    "sustained_speed_m_s": "mean hand speed of a Sustained movement (m/s)",
    "sudden_speed_m_s": "mean hand speed of a Sudden movement (m/s)",
    "min_sustained_s": "shortest Sustained movement (s)",
    "min_sudden_s": "shortest Sudden movement (s)",
    "rest_s": "rest at each waypoint (s)",
    "start_rest_s": "rest at the start pose (s)",
    "end_rest_s": "rest at the end (s)",
    "indirect_bulge_ratio": "height of an Indirect arc / the part of the chord it spans",
    "indirect_arc_chord_m": "longest part of a movement's chord one Indirect arc spans (m)",
    "free_via_points": "via points of a Free movement",
    "via_speed_ratio": "speed at a via point / the stroke's mean speed",
    "retreats_per_movement": "retreats per Hesitant movement",
    "retreat_depth_m": "how far the hand backs off (m)",
    "retreat_back_s": "duration of the backing off (s, sudden)",
    "retreat_resume_s": "duration of the recovery (s)",
    "retreat_ramp_s": "time for the forward stroke to halt before a retreat (s)",
    "arc_height_ratio": "height of an Arc-like retreat / its depth",
    "retreat_at": "movement phases at which the retreats start",
    "tremor_m": "RMS of the hand's seeded, smooth tremor (m)",
    "tremor_hz": "highest tremor frequency (Hz)",
    "duration_jitter": "seeded relative jitter of each movement's duration",
    "light_wrist_turn_deg": "Light Weight: how far the hand turns the free flange (the last "
    "joint) in each movement, one way, then back in the next (deg)",
}


def teaching_table_markdown(table: TeachingTable = TEACHING_TABLE) -> str:
    """The numbers the paper leaves open, with their meaning."""
    rows = ["| setting | value | meaning |", "|---|---|---|"]
    for key, meaning in _TEACHING_DOC.items():
        rows.append(f"| `{key}` | {getattr(table, key)} | {meaning} |")
    return "\n".join(rows)


def thresholds_table_markdown() -> str:
    """The threshold table (labanrec/laban/thresholds.py): each entry's documentation and
    the published measurements behind its value (``THRESHOLD_SOURCES``)."""

    doc = inspect.getdoc(Thresholds) or ""
    entries: dict[str, str] = {}
    current = None
    for line in doc.split("Attributes:", 1)[-1].splitlines():
        match = re.match(r"^    (\w+): (.*)$", line)
        if match:
            current = match.group(1)
            entries[current] = match.group(2).strip()
        elif current and line.startswith("        "):
            entries[current] += " " + line.strip()
    rows = ["| threshold | value | meaning | source |", "|---|---|---|---|"]
    for key, value in DEFAULT_THRESHOLDS.as_dict().items():
        rows.append(
            f"| `{key}` | {value} | {entries.get(key, '')} | {THRESHOLD_SOURCES.get(key, '')} |"
        )
    return "\n".join(rows)


SECTIONS = {
    "expression-table": expression_table_markdown,
    "teaching-table": teaching_table_markdown,
    "thresholds-table": thresholds_table_markdown,
}


def _replacement(table: str) -> Callable[[re.Match[str]], str]:
    return lambda m: m.group(1) + table + m.group(2)


def update_readme(text: str) -> str:
    """The README text with every generated section replaced by the current table."""
    for name, make in SECTIONS.items():
        pattern = re.compile(rf"(<!-- {name}:start -->\n).*?(\n<!-- {name}:end -->)", re.S)
        text = pattern.sub(_replacement(make()), text)
    return text


if __name__ == "__main__":  # python -m labanrec.cli.tables README.md
    import sys
    from pathlib import Path

    target = Path(sys.argv[1] if len(sys.argv) > 1 else "README.md")
    target.write_text(update_readme(target.read_text()))
