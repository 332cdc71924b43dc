"""``desmrta replay``: animate a finished run (a ``desmrta run --out`` folder, or a study
run that kept its trace)."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    required=True,
    help="the file to write: FILE.gif, FILE.mp4 (needs ffmpeg) or FILE.html",
)
@click.option(
    "--fps", type=click.IntRange(min=1), default=10, show_default=True, help="frames per second"
)
@click.option(
    "--speed",
    type=click.FloatRange(min=0, min_open=True),
    default=1.0,
    show_default=True,
    help="simulated seconds per second of playback",
)
@click.option("--from", "from_s", type=float, help="start at this simulated time [s]")
@click.option("--to", "to_s", type=float, help="end at this simulated time [s]")
@click.option(
    "--world",
    type=click.Path(path_type=Path),
    help="the world to draw (default: the one run.json names)",
)
@click.option(
    "--scenario",
    type=click.Path(path_type=Path),
    help="the run's scenario file, for task places and cones (default: the one run.json names)",
)
@click.option(
    "--run",
    "study_run",
    type=click.IntRange(min=0),
    help="RUN_DIR is a study's folder: replay its run N (the journal's index; it must have "
    "kept its trace)",
)
@click.option(
    "--size",
    "size_px",
    type=click.IntRange(min=50),
    default=720,
    show_default=True,
    help="the map's longer side in pixels",
)
def replay(
    run_dir: Path,
    out: Path,
    fps: int,
    speed: float,
    from_s: float | None,
    to_s: float | None,
    world: Path | None,
    scenario: Path | None,
    size_px: int,
    study_run: int | None,
) -> None:
    """Animate the run in RUN_DIR (or run N of the study in RUN_DIR, with --run N): map,
    robots and their paths, cones, people, predicted tracks, tasks, and captions."""
    from desmrta.replay import write_replay

    result = write_replay(
        run_dir,
        out,
        fps=fps,
        speed=speed,
        from_s=from_s,
        to_s=to_s,
        world=world,
        scenario=scenario,
        size_px=size_px,
        study_run=study_run,
    )
    for note in result.notes:
        click.echo(f"note: {note}", err=True)
    click.echo(
        f"wrote {result.out}: {result.frames} frames, {result.width} × {result.height} px, "
        f"t = {result.from_s:g}–{result.to_s:g} s"
    )
