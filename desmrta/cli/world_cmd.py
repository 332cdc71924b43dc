"""``desmrta world``: inspect maps."""

from __future__ import annotations

from pathlib import Path

import click

from desmrta.plugins import default_registries
from desmrta.scenario.load import load_world


@click.group()
def world() -> None:
    """Inspect worlds."""


@world.command()
@click.argument("path", type=click.Path(path_type=Path))
@click.option("--png", type=click.Path(path_type=Path), help="draw the map to this PNG file")
@click.option("--json", "as_json", is_flag=True, help="print exactly one JSON object on stdout")
def show(path: Path, png: Path | None, as_json: bool) -> None:
    """Describe the world at PATH (a folder or map file); optionally draw it."""
    w = load_world(path, default_registries(), file=None, field=str(path))
    if png is not None:
        from desmrta.maps.draw import draw_world

        draw_world(w, png)
    b = w.bounds
    if as_json:
        from desmrta.api import dumps_record

        click.echo(
            dumps_record(
                {
                    "name": w.name,
                    "source": str(w.source),
                    "bounds_m": list(b),
                    "size_m": [b[2] - b[0], b[3] - b[1]],
                    "free_area_m2": w.free.area,
                    "rooms": sorted(w.rooms),
                    "doors": sorted(w.doors),
                    "spots": [
                        {"name": s.name, "role": s.role, "xy": [s.xy[0], s.xy[1]]}
                        for s in w.spots.values()
                    ],
                    "content_hash": w.content_hash,
                    "png": None if png is None else str(png),
                }
            )
        )
        return
    click.echo(
        f"{w.name}: {b[2] - b[0]:.2f} × {b[3] - b[1]:.2f} m, free area {w.free.area:.1f} m², "
        f"{len(w.rooms)} room(s), {len(w.doors)} door(s), {len(w.spots)} spot(s)"
    )
    for s in w.spots.values():
        click.echo(f"  {s.name:<16} {s.role:<9} ({s.xy[0]:.2f}, {s.xy[1]:.2f})")
    if png is not None:
        click.echo(f"wrote {png}")


@world.command("import-ros")
@click.argument("map_yaml", type=click.Path(path_type=Path))
@click.option(
    "--out", type=click.Path(path_type=Path), required=True, help="the world folder to write"
)
@click.option("--name", help="the world's name (default: the folder's name)")
@click.option(
    "--spots",
    type=click.Path(path_type=Path),
    help="TOML file of named places: [spots.NAME] with xy = [x, y] and role",
)
@click.option("--free-thresh", type=float, help="replace the YAML's free_thresh")
@click.option("--occupied-thresh", type=float, help="replace the YAML's occupied_thresh")
@click.option(
    "--lethal",
    type=int,
    default=100,
    show_default=True,
    help="occupancy (1–100) from which a cell is a wall; unknown always is",
)
@click.option(
    "--simplify-m",
    type=float,
    help="outline tolerance in metres (default: half a cell; 0 keeps every cell edge)",
)
@click.option(
    "--min-island-m2", type=float, default=0.0, help="drop free regions smaller than this"
)
@click.option(
    "--min-hole-m2",
    type=float,
    default=0.0,
    help="make enclosed wall/unknown specks smaller than this free",
)
@click.option("--force", is_flag=True, help="overwrite the import's files in a non-empty folder")
def import_ros(
    map_yaml: Path,
    out: Path,
    name: str | None,
    spots: Path | None,
    free_thresh: float | None,
    occupied_thresh: float | None,
    lethal: int,
    simplify_m: float | None,
    min_island_m2: float,
    min_hole_m2: float,
    force: bool,
) -> None:
    """Write a world folder from the ROS map_server map MAP_YAML (Nav2's rules)."""
    from desmrta.maps.rosimport import ImportOptions, import_ros_map

    regs = default_registries()
    options = ImportOptions(
        name=name,
        free_thresh=free_thresh,
        occupied_thresh=occupied_thresh,
        lethal=lethal,
        simplify_m=simplify_m,
        min_island_m2=min_island_m2,
        min_hole_m2=min_hole_m2,
        spots=spots,
        force=force,
    )
    result = import_ros_map(
        map_yaml,
        out,
        options,
        load=lambda p: load_world(p, regs, file=None, field="--out"),
    )
    for warning in result.warnings:
        click.echo(f"warning: {warning}", err=True)
    occ, w = result.occupancy, result.world
    rows, cols = occ.shape
    c = occ.counts()
    click.echo(
        f"{map_yaml}: {cols} × {rows} px at {occ.meta.resolution_m:g} m "
        f"({occ.meta.mode}, free {c['free']}, occupied {c['occupied']}, unknown {c['unknown']}"
        + (f", between {c['between']}" if c["between"] else "")
        + ")"
    )
    click.echo(
        f"wrote {result.out}/: {', '.join(result.files)}; free area {w.free.area:.1f} m², "
        f"{result.walls} wall feature(s), {len(w.spots)} spot(s)"
    )
