"""Seeded answers of made-up participants, with effects you set: to show and test the analysis.

The output is marked as simulated: a ``# SIMULATED`` first line (which the analysis reads
and repeats in every table, report and figure) and participant ids ``sim-001``...

Model, per participant and stimulus: each item of a subscale is
``round(centre + effect[subscale][stimulus] + participant + occasion + noise)``, clipped to the
scale's range, where ``participant ~ N(0, 0.6)`` is shared by all the participant's answers of
that subscale, ``occasion ~ N(0, 0.5)`` by the items of one video (what makes the items
agree: Cronbach's alpha), and ``noise ~ N(0, 0.7)`` is per item. Labels: three distinct words
per video, from the stimulus's own word list with probability 0.8, else from another's.
NARS: once per participant, 14 items (S3 reverse-worded: ``_r``).
"""

from __future__ import annotations

import csv
import io
import math
import os
import secrets
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from labanrec.errors import InputError
from labanrec.io.mcapfile import check_output_path
from labanrec.study.answers import LABEL_ITEM, SCALES, SIMULATED_MARK

OWN_WORD_SHARE = 0.8
"""Chance that a label is one of the stimulus's own words."""
STIMULI = ("happy", "sad", "angry", "shy", "spoke-like-hesitant", "arc-like-hesitant")

ITEMS: dict[str, tuple[str, ...]] = {
    "rosas.competence": (
        "capable",
        "responsive",
        "interactive",
        "reliable",
        "competent",
        "knowledgeable",
    ),
    "rosas.warmth": ("happy", "feeling", "social", "organic", "compassionate", "emotional"),
    "rosas.discomfort": ("scary", "strange", "awkward", "dangerous", "awful", "aggressive"),
    "godspeed.likeability": ("like", "friendly", "kind", "pleasant", "nice"),
    "godspeed.intelligence": (
        "competent",
        "knowledgeable",
        "responsible",
        "intelligent",
        "sensible",
    ),
    "nars.s1": ("1", "2", "3", "4", "5", "6"),
    "nars.s2": ("1", "2", "3", "4", "5"),
    "nars.s3": ("1_r", "2_r", "3_r"),
}
"""The items simulated: RoSAS and Godspeed by their adjectives, NARS by number."""

DEFAULT_EFFECTS: dict[str, dict[str, float]] = {
    "rosas.competence": {"spoke-like-hesitant": -1.6, "arc-like-hesitant": -1.4},
    "rosas.discomfort": {"angry": 1.5},
    "godspeed.likeability": {"shy": 0.5, "spoke-like-hesitant": -0.5, "angry": -0.6},
    "godspeed.intelligence": {"shy": 0.5, "spoke-like-hesitant": -0.5},
}
"""Shifts (scale points) from each subscale's centre, after the paper's findings: both
Hesitant variants less competent than the others, Shy more likeable and intelligent than
Spoke-Like Hesitant; Angry more discomforting. RoSAS warmth has no effect."""

WORDS: dict[str, tuple[str, ...]] = {
    "happy": ("happy", "joyful", "excited", "cheerful", "playful"),
    "sad": ("sad", "tired", "gloomy", "bored", "Sad."),
    "angry": ("angry", "aggressive", "frustrated", "annoyed", "ANGRY!"),
    "shy": ("shy", "timid", "nervous", "curious", "calm"),
    "spoke-like-hesitant": ("hesitant", "unsure", "confused", "cautious", "robotic"),
    "arc-like-hesitant": ("hesitant", "unsure", "careful", "cautious", "Hesitant "),
}
"""Each stimulus's label words (with some case, punctuation and words a lexicon may lack)."""


@dataclass(frozen=True)
class SimulationConfig:
    """What the simulator makes.

    Attributes:
        participants: How many.
        seed: The seed (the same seed and settings give the same file).
        effects: Subscale -> stimulus -> shift in scale points (others 0).
        stimuli: The stimuli, in order.
        words: Stimulus -> its label words.
    """

    participants: int = 30
    seed: int = 0
    effects: Mapping[str, Mapping[str, float]] = field(default_factory=lambda: DEFAULT_EFFECTS)
    stimuli: Sequence[str] = STIMULI
    words: Mapping[str, Sequence[str]] = field(default_factory=lambda: WORDS)

    def check(self) -> None:
        if not 2 <= self.participants <= 100_000:
            raise InputError(f"--participants {self.participants} is outside 2..100000")
        for scale, shifts in self.effects.items():
            if scale not in ITEMS or not SCALES[scale].per_stimulus:
                choices = ", ".join(k for k in ITEMS if SCALES[k].per_stimulus)
                raise InputError(f"effect on {scale!r}: not a simulated subscale ({choices})")
            spec = SCALES[scale]
            for stimulus, shift in shifts.items():
                if stimulus not in self.stimuli:
                    raise InputError(
                        f"effect on {stimulus!r}: not a stimulus ({', '.join(self.stimuli)})"
                    )
                span = spec.high - spec.low
                if not (math.isfinite(shift) and abs(shift) <= span):  # beyond: every answer
                    raise InputError(  # is held at an end of the scale (NaN: internal error)
                        f"effect {scale}:{stimulus}={shift}: the shift must be a number within "
                        f"+-{span:g}, the range of {scale}'s answers ({spec.low:g}..{spec.high:g})"
                    )


def parse_effect(text: str) -> tuple[str, str, float]:
    """``SUBSCALE:STIMULUS=SHIFT`` (e.g. ``rosas.warmth:shy=1.5``) -> its parts."""
    try:
        target, shift = text.split("=")
        scale, stimulus = target.split(":")
        return scale.strip(), stimulus.strip(), float(shift)
    except ValueError:
        raise InputError(f"--effect takes SUBSCALE:STIMULUS=SHIFT (got {text!r})") from None


def simulate_rows(config: SimulationConfig) -> list[tuple[str, str, str, str]]:
    """The answers, rows of (participant, stimulus, item, value)."""
    config.check()
    rng = np.random.default_rng(config.seed)
    rows: list[tuple[str, str, str, str]] = []
    digits = max(3, len(str(config.participants)))
    for k in range(1, config.participants + 1):
        who = f"sim-{k:0{digits}d}"
        for scale in ("nars.s1", "nars.s2", "nars.s3"):
            spec = SCALES[scale]
            centre = (spec.low + spec.high) / 2
            trait = rng.normal(0.0, 0.7)
            for item in ITEMS[scale]:
                raw = centre + trait + rng.normal(0.0, 0.7)
                if item.endswith("_r"):
                    raw = spec.low + spec.high - raw
                value = int(np.clip(np.rint(raw), spec.low, spec.high))
                rows.append((who, "", f"{scale}.{item}", str(value)))
        person = {s: rng.normal(0.0, 0.6) for s in ITEMS if SCALES[s].per_stimulus}
        for stimulus in config.stimuli:
            for scale, bias in person.items():
                spec = SCALES[scale]
                centre = (spec.low + spec.high) / 2
                shift = float(config.effects.get(scale, {}).get(stimulus, 0.0))
                occasion = rng.normal(0.0, 0.5)
                for item in ITEMS[scale]:
                    raw = centre + shift + bias + occasion + rng.normal(0.0, 0.7)
                    value = int(np.clip(np.rint(raw), spec.low, spec.high))
                    rows.append((who, stimulus, f"{scale}.{item}", str(value)))
            own = list(dict.fromkeys(config.words.get(stimulus, ())))
            others = [
                w
                for s in config.stimuli
                if s != stimulus
                for w in config.words.get(s, ())
                if w not in own
            ]
            others = list(dict.fromkeys(others))
            candidates = own + others
            weights = np.array(
                [OWN_WORD_SHARE / max(len(own), 1)] * len(own)
                + [(1 - OWN_WORD_SHARE) / max(len(others), 1)] * len(others)
            )
            picks: list[int] = []
            if candidates:
                drawn = rng.choice(
                    len(candidates),
                    size=min(3, len(candidates)),
                    replace=False,
                    p=weights / weights.sum(),
                )
                picks = [int(i) for i in drawn]
            chosen = [candidates[int(i)] for i in picks]
            rows.extend((who, stimulus, LABEL_ITEM, word) for word in chosen)
    return rows


def simulate(config: SimulationConfig, output: str | Path, *, force: bool = False) -> Path:
    """Write simulated answers to ``output`` (the long CSV, marked as simulated).

    Raises:
        OutputExistsError: ``output`` exists and ``force`` is False.
        InputError: a setting is out of range, the file cannot be written.
    """
    output = Path(output)
    check_output_path(output, force, what="an answers CSV")  # never a device, even --force
    rows = simulate_rows(config)
    effects = (
        "; ".join(
            f"{scale}:{stim}={shift:+g}"
            for scale, shifts in config.effects.items()
            for stim, shift in shifts.items()
        )
        or "none"
    )
    buffer = io.StringIO()
    buffer.write(
        f"{SIMULATED_MARK} answers, not data from people: labanrec study simulate "
        f"--participants {config.participants} --seed {config.seed}\n"
    )
    buffer.write(f"# effects (scale points): {effects}\n")
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["participant", "stimulus", "item", "value"])
    writer.writerows(rows)
    temp = output.with_name(f".{output.name}.{secrets.token_hex(4)}.tmp")
    try:
        temp.write_text(buffer.getvalue(), encoding="utf-8")
        os.replace(temp, output)
    except OSError as exc:
        raise InputError(f"cannot write: {exc.strerror or exc}", path=output) from None
    finally:
        temp.unlink(missing_ok=True)
    return output
