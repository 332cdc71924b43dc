"""``desmrta tracking``: check the people tracker against recorded pedestrians."""

from __future__ import annotations

import json
from pathlib import Path

import click

from desmrta.people.prediction import evaluate as evaluate_tracks
from desmrta.people.recorded import read_csv, read_eth_ucy
from desmrta.spec.model import TrackingSpec


@click.group()
def tracking() -> None:
    """Check the tracker's predictions on recorded people."""


@tracking.command()
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--observe", default=8, show_default=True, help="observed steps per window")
@click.option("--predict", default=12, show_default=True, help="predicted steps per window")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["eth-ucy", "csv"]),
    help="the file's format (default: csv for a .csv file, eth-ucy otherwise)",
)
@click.option(
    "--fps", default=25.0, show_default=True, help="eth-ucy: frame ids per second (sgan files: 25)"
)
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def evaluate(
    file: Path, observe: int, predict: int, fmt: str | None, fps: float, as_json: bool
) -> None:
    """ADE/FDE [m] of the tracker's constant-velocity prediction over every window of
    OBSERVE + PREDICT consecutive samples of each person in FILE (sliding by one sample).

    The tracker is desmrta's own (desmrta.people.tracking.Tracker) with the scenario defaults of
    [tracking]; the last-step constant velocity model is scored on the same windows.
    """
    if fmt is None:
        fmt = "csv" if file.suffix.lower() == ".csv" else "eth-ucy"
    if fps <= 0:
        raise click.BadParameter(f"expected a number > 0, found {fps:g}", param_hint="--fps")
    tracks = read_csv(file) if fmt == "csv" else read_eth_ucy(file, fps=fps)
    result = evaluate_tracks(tracks, observe=observe, predict=predict, tracking=TrackingSpec())
    r = result
    # the step comes from the data: said in seconds and, for frame ids, in frames
    frames = {"fps": fps, "frame_step": round(r.step_s * fps, 6)} if fmt == "eth-ucy" else {}
    for warning in r.warnings:
        click.echo(f"warning: {file}: {warning}", err=True)
    if as_json:
        click.echo(json.dumps({"file": str(file), "format": fmt, **r.to_dict(), **frames}))
        return
    click.echo(
        f"{file}: {r.people} people, {r.people_evaluated} with windows; {r.windows} windows of "
        f"{r.observe} observed + {r.predict} predicted steps {r.step_s:g} s apart "
        f"({r.observe * r.step_s:g} s observed, {r.predict * r.step_s:g} s predicted)"
    )
    how = "the most common time between a person's samples"
    if frames:
        how += f": every {frames['frame_step']:g} frame ids at --fps {fps:g}"
    click.echo(
        f"  sampling step {r.step_s:g} s, inferred from the data ({how}); median speed "
        f"between samples {r.median_speed_mps:.2f} m/s"
    )
    click.echo(f"  {'':<28}{'ADE [m]':>9}{'FDE [m]':>9}")
    for name, s in (
        ("tracker (CV Kalman filter)", r.tracker),
        ("last-step constant velocity", r.last_velocity),
    ):
        click.echo(f"  {name:<28}{s.ade_m:>9.3f}{s.fde_m:>9.3f}")
    t = r.tracking
    click.echo(
        f"  tracking: noise_m={t.noise_m:g}, process_noise={t.process_noise:g}, "
        f"initial_speed_std_mps={t.initial_speed_std_mps:g}"
    )
