"""``labanrec study``: the survey's analysis and the answer simulator (thin over labanrec.study).

``labanrec study ANSWERS.csv`` is ``labanrec study analyze ANSWERS.csv``; ``labanrec study
simulate`` makes answers to try it on.
"""

from __future__ import annotations

from pathlib import Path

import click

from labanrec.cli.output_path import OutputPath
from labanrec.errors import InputError


class _DefaultToAnalyze(click.Group):
    """A group whose first argument, when it is not a subcommand, is the answers of ``analyze``."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["analyze", *args]
        return super().parse_args(ctx, args)


@click.group(cls=_DefaultToAnalyze)
def study() -> None:
    """The survey's analysis: `labanrec study ANSWERS.csv` (= `study analyze`), `study simulate`.

    ANSWERS.csv is the long layout: participant, stimulus, item, value; see `labanrec study
    analyze --help` and the README.
    """


@study.command()
@click.argument("answers", type=click.Path(path_type=Path))
@click.option(
    "--lexicon",
    type=click.Path(path_type=Path),
    help="Word -> valence, arousal, dominance CSV (NRC VAD, Warriner et al.; none is shipped).",
)
@click.option(
    "-o",
    "--output",
    "output_dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for the report, tables and figures (default: ANSWERS's stem + -study).",
)
@click.option(
    "--order-sheet",
    type=click.Path(path_type=Path),
    help="The survey's order sheet (labanrec render --order random): answers may name videos.",
)
@click.option("--force", is_flag=True, help="Overwrite files already in the folder.")
def analyze(
    answers: Path,
    lexicon: Path | None,
    output_dir: Path | None,
    order_sheet: Path | None,
    force: bool,
) -> None:
    """Score ANSWERS (RoSAS, Godspeed, NARS, Cronbach's alpha), map the labels to VAD, and
    compare the stimuli (repeated-measures ANOVA, Tukey HSD); write report.md, CSV tables
    and PNG figures.

    ANSWERS rows: participant, stimulus, item (INSTRUMENT.SUBSCALE.NAME, e.g.
    rosas.competence.capable, godspeed.likeability.friendly, nars.s1.3; a NAME ending in _r
    is reverse-scored; `label` for a free-text label, one row each), value.
    """
    # lazy: start-up cost (pandas, pingouin, matplotlib)
    from labanrec.study.analysis import analyze as run_analyze
    from labanrec.study.answers import load_order_sheet, read_answers
    from labanrec.study.lexicon import load_lexicon
    from labanrec.study.report import summary_lines, write_outputs

    if answers.is_dir():  # no name to put the default folder beside (exit 3 before)
        raise InputError("is a folder, not an answers CSV", path=answers)
    folder = output_dir or answers.with_name(f"{answers.stem}-study")
    words = load_lexicon(lexicon) if lexicon is not None else None
    videos = load_order_sheet(order_sheet) if order_sheet is not None else None
    result = run_analyze(read_answers(answers, videos), words)
    given = [p for p in (answers, lexicon, order_sheet) if p is not None]
    written = write_outputs(result, folder, force=force, inputs=given)
    for line in summary_lines(result):
        click.echo(line)
    if result.coverage is not None:
        c = result.coverage
        click.echo(
            f"labels: {c.valued} of {c.labels} valued; {c.unknown_count} words not in "
            f"the lexicon ({len(c.unknown_words)} distinct)"
        )
    click.echo(f"wrote {len(written)} files to {folder}/ (report: {folder / 'report.md'})")


@study.command()
@click.option(
    "-o",
    "--output",
    type=OutputPath(),
    required=True,
    help="Answers CSV to write.",
)
@click.option("--participants", type=int, default=30, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--effect",
    "effects",
    multiple=True,
    help="SUBSCALE:STIMULUS=SHIFT in scale points, e.g. rosas.warmth:shy=1.5 (repeat; "
    "replaces the defaults, which follow the paper's findings).",
)
@click.option("--no-effects", is_flag=True, help="No effect at all (the null hypothesis).")
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
def simulate(
    output: Path,
    participants: int,
    seed: int,
    effects: tuple[str, ...],
    no_effects: bool,
    force: bool,
) -> None:
    """Write seeded SIMULATED answers with known effects (marked as simulated throughout)."""
    # lazy: start-up cost (numpy)
    from labanrec.study.simulate import DEFAULT_EFFECTS, SimulationConfig, parse_effect
    from labanrec.study.simulate import simulate as run_simulate

    chosen: dict[str, dict[str, float]] = {}
    if effects and no_effects:
        raise click.UsageError("give --effect or --no-effects, not both")
    if effects:
        for text in effects:
            scale, stimulus, shift = parse_effect(text)
            chosen.setdefault(scale, {})[stimulus] = shift
    elif not no_effects:
        chosen = {k: dict(v) for k, v in DEFAULT_EFFECTS.items()}
    config = SimulationConfig(participants=participants, seed=seed, effects=chosen)
    path = run_simulate(config, output, force=force)
    click.echo(f"wrote {path}: SIMULATED answers of {participants} participants (seed {seed})")
