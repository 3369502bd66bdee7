"""``labanrec render``: survey videos of recordings (a thin layer over labanrec.viz.render)."""

from __future__ import annotations

from pathlib import Path

import click

from labanrec.cli.arm_options import arm_from_options, robot_options
from labanrec.cli.output_path import OutputPath
from labanrec.cli.progress import progress
from labanrec.errors import InputError


def parse_size(text: str) -> tuple[int, int]:
    """``WxH`` (pixels) -> (width, height)."""
    parts = text.lower().split("x")
    try:
        width, height = (int(p) for p in parts)
    except ValueError:
        raise InputError(
            f"--size takes WIDTHxHEIGHT in pixels, e.g. 640x480 (got {text!r})"
        ) from None
    return width, height


@click.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    type=OutputPath(),
    required=True,
    help="MP4 to write (with --order random: the stem of OUT-01.mp4... and OUT-order.csv).",
)
@click.option(
    "--camera",
    type=click.Choice(["front", "side", "top", "iso"]),
    default="front",
    show_default=True,
    help="Where the camera looks from.",
)
@click.option("--size", default="640x480", show_default=True, help="WxH of one view (even).")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Frames per second.")
@click.option("--grid", is_flag=True, help="The files side by side in one video.")
@click.option("--caption", is_flag=True, help="Show the expression and the time.")
@click.option(
    "--order",
    type=click.Choice(["given", "random"]),
    default="given",
    show_default=True,
    help="random: one video per file in a seeded order, and the order sheet.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of --order random.")
@click.option("--topic", default="/joint_states", show_default=True, help="JointState topic.")
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
@click.option("--quiet", is_flag=True, help="No progress.")
@robot_options
def render(
    files: tuple[Path, ...],
    output: Path,
    camera: str,
    size: str,
    fps: float,
    grid: bool,
    caption: bool,
    order: str,
    seed: int,
    topic: str,
    force: bool,
    quiet: bool,
    robot: str | None,
    ee_frame: str | None,
    limits_file: Path | None,
) -> None:
    """Render FILES (recordings, retimed files, replay logs) to an H.264 MP4, headless.

    Without --grid the files play one after another. --order random --seed N writes one
    video per file, numbered in a seeded random order, and OUT-order.csv, the sheet that
    maps each video to its stimulus (what a survey needs).
    """
    # lazy: start-up cost (--help must not load MuJoCo)
    from labanrec.viz.render import RenderOptions, render_survey
    from labanrec.viz.render import render as run_render

    width, height = parse_size(size)
    options = RenderOptions(
        camera=camera, width_px=width, height_px=height, fps=fps, grid=grid, caption=caption
    )
    arm = arm_from_options(robot, ee_frame, limits_file)
    # The shared progress (a bar on a terminal; off one, a start and an end line: 24 s of
    # silence had passed for 1,293 frames), in seconds of video.
    with progress(f"render {output.name}", not quiet, work="of video to render") as bar:

        def frames(done: int, total: int) -> None:
            if bar is not None:
                bar(done / fps, total / fps)

        if order == "random":
            sheet = render_survey(list(files), output, seed, options, force=force, topic=topic,
                                  progress=frames, arm=arm)  # fmt: skip
        else:
            result = run_render(list(files), output, options, force=force, topic=topic,
                                progress=frames, arm=arm)  # fmt: skip
    if order == "random":
        for position, video in enumerate(sheet.videos, 1):
            click.echo(
                f"wrote {video.path}: {video.frames} frames, {video.duration_s:.2f} s "
                f"(stimulus {position})"
            )
        click.echo(f"wrote {sheet.path}: the order of {len(sheet.videos)} videos (seed {seed})")
        return
    click.echo(
        f"wrote {result.path}: {result.frames} frames, {result.width_px}x{result.height_px}, "
        f"{result.duration_s:.2f} s at {result.fps:g} fps ({result.backend}, "
        f"{result.frames / max(result.render_s, 1e-9):.0f} frames/s rendered)"
    )
