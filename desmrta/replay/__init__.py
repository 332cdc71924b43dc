"""Animate a finished run from its trace: a GIF, an MP4 or a self-contained HTML page.

``write_replay`` reads a ``desmrta run --out`` folder, finds its world (and scenario),
rebuilds the state of the run at each frame from ``trace.jsonl`` and renders it. The
output is written to a temporary file next to it and renamed: nothing is half-written.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from desmrta.errors import UserError
from desmrta.outputs import atomic_path
from desmrta.plugins import Registries, default_registries
from desmrta.replay.record import RUN_JSON, RunFiles, read_run
from desmrta.replay.scene import Scene, resolve_scene
from desmrta.replay.timeline import Timeline, build_timeline, frame_times
from desmrta.replay.view import Layout, layout_for

__all__ = ["FORMATS", "ReplayResult", "write_replay"]

FORMATS = {".gif": "gif", ".mp4": "mp4", ".html": "html", ".htm": "html"}
# an hour of the run at 10 frames a second, 1×: more is a mistake in --fps or --speed
MAX_FRAMES = 36_000


@dataclass(frozen=True)
class ReplayResult:
    """What was written: the file, its frames and size, and what had to be guessed."""

    out: Path
    frames: int
    width: int
    height: int
    from_s: float
    to_s: float
    notes: list[str] = field(default_factory=list)


def write_replay(
    run_dir: str | Path,
    out: str | Path,
    *,
    fps: int = 10,
    speed: float = 1.0,
    from_s: float | None = None,
    to_s: float | None = None,
    world: Path | None = None,
    scenario: Path | None = None,
    size_px: int = 720,
    registries: Registries | None = None,
    study_run: int | None = None,
) -> ReplayResult:
    """Animate the run in ``run_dir`` into ``out`` (``.gif``, ``.mp4`` or ``.html``).

    Args:
        run_dir: a ``desmrta run --out`` folder (``run.json`` and ``trace.jsonl``), or with
            ``study_run`` a study's output folder.
        out: the file to write; its suffix chooses the format.
        fps: frames per second of the output.
        speed: simulated seconds per second of playback (a frame every ``speed / fps`` s).
        from_s, to_s: the stretch of the run to show (default: all of it).
        world: the world to draw (default: the scenario's, then ``run.json``'s
            ``world_path``).
        scenario: the scenario file (default: ``run.json``'s ``scenario_file``).
        size_px: the map's longer side in pixels.
        registries: plugins (world loaders) to use.
        study_run: the run of the study to replay (its journal ``index``, ``--run N``);
            the run must have kept its trace (``traces/RUN_ID.jsonl``).

    Raises:
        UserError: a bad run folder, trace, option or output file; MP4 without ffmpeg.
    """
    out = Path(out)
    kind = FORMATS.get(out.suffix.lower())
    if kind is None:
        raise UserError(
            f"unknown output type {out.suffix or '(no suffix)'!r}: expected a .gif, .mp4 "
            "or .html file",
            file=out,
        )
    for name, value in (("--fps", fps), ("--speed", speed), ("--size", size_px)):
        if not value > 0:
            raise UserError(f"expected a number > 0, found {value}", field=name)
    run = _read(Path(run_dir), study_run)
    start, end = _window(run, from_s, to_s)
    times = frame_times(start, end, speed / fps)
    if len(times) > MAX_FRAMES:
        raise UserError(
            f"expected at most {MAX_FRAMES} frames, found {len(times)} for "
            f"{end - start:g} s at --fps {fps} and --speed {speed:g}; raise --speed, "
            "lower --fps or show less of the run (--from/--to)",
            field="--speed",
        )
    if kind == "mp4":
        from desmrta.replay.movie import ffmpeg_available

        if not ffmpeg_available():
            raise UserError(
                "MP4 needs ffmpeg, which is not installed (not on PATH); write a .gif or "
                ".html replay instead, or install ffmpeg",
                file=out,
            )
    if out.is_dir():
        raise UserError("expected a file to write, found a folder", file=out)
    if not out.parent.is_dir():
        raise UserError("the folder does not exist", file=out.parent)
    scene = resolve_scene(
        run, registries or default_registries(), world_path=world, scenario_path=scenario
    )
    tl = build_timeline(run, scene, times)
    layout = layout_for(scene.world, size_px)
    _render_atomically(out, kind, run, scene, tl, layout, fps)
    return ReplayResult(out, tl.frames, layout.width, layout.height, start, end, list(scene.notes))


def _read(folder: Path, study_run: int | None) -> RunFiles:
    from desmrta.replay.study_run import is_study, kept_runs, read_study_run, with_trace

    if study_run is not None:
        return read_study_run(folder, study_run)
    if is_study(folder) and not (folder / RUN_JSON).exists():
        raise UserError(
            f"a study folder: choose one of its runs with --run N "
            f"({with_trace(kept_runs(folder))})",
            file=folder,
        )
    return read_run(folder)


def _window(run: RunFiles, from_s: float | None, to_s: float | None) -> tuple[float, float]:
    first, last = float(run.t[0]), run.end_s
    start = first if from_s is None else from_s
    end = last if to_s is None else min(to_s, last)
    if not first - 1e-9 <= start <= last:
        raise UserError(
            f"expected a time within the run ({first:g}–{last:g} s), found {start:g}",
            field="--from",
        )
    if end <= start:
        raise UserError(
            f"expected a time after the replay's start ({start:g} s), found {end:g}",
            field="--to",
        )
    return start, end


def _render_atomically(
    out: Path, kind: str, run: RunFiles, scene: Scene, tl: Timeline, layout: Layout, fps: int
) -> None:
    # the writers choose the format from the file name, which atomic_path keeps
    try:
        with atomic_path(out) as tmp:
            if kind == "html":
                from desmrta.replay.page import page_data, render_page

                text = render_page(page_data(run, scene, tl, layout, fps, scene.notes))
                tmp.write_text(text, encoding="utf-8")
            else:
                from desmrta.replay.movie import write_movie

                write_movie(tmp, kind, run, scene, tl, layout, fps)
    except OSError as exc:
        raise UserError(f"cannot write: {exc.strerror or exc}", file=out) from None
