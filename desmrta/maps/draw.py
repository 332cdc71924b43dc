"""Draw a world (free space, walls, rooms, doors, spots) to a PNG with matplotlib."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from desmrta.errors import UserError
from desmrta.outputs import atomic_path
from desmrta.spec.world import World

ROLE_COLOURS = {"dock": "tab:blue", "task": "tab:red", "waypoint": "tab:green"}
WALL_COLOUR = "#444444"


def draw_map(ax: Any, world: World, *, spots: bool = True, names: bool = True) -> None:
    """Draw ``world`` into the matplotlib axes ``ax`` (in metres; no limits or labels set).

    Args:
        ax: the axes to draw into.
        world: the world.
        spots: also draw the named spots.
        names: write the rooms' and spots' names (small panels are clearer without).
    """
    from shapely.geometry import MultiPolygon, Polygon

    def polys(geom: Any) -> list[Polygon]:
        if isinstance(geom, Polygon):
            return [geom]
        if isinstance(geom, MultiPolygon):
            return list(geom.geoms)
        return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon)]

    ax.set_facecolor(WALL_COLOUR)
    for p in polys(world.free):
        ax.fill(*p.exterior.xy, color="white", zorder=1)
        for hole in p.interiors:
            ax.fill(*hole.xy, color=WALL_COLOUR, zorder=2)
    for name, room in world.rooms.items():
        for p in polys(room):
            ax.plot(*p.exterior.xy, color="tab:purple", lw=0.6, ls=":", zorder=3)
            if names:
                c = p.representative_point()
                ax.text(c.x, c.y, name, fontsize=6, color="tab:purple", ha="center", zorder=4)
    for door in world.doors.values():
        geom = door.boundary if door.geom_type == "Polygon" else door
        for line in getattr(geom, "geoms", [geom]):
            ax.plot(*line.xy, color="tab:orange", lw=2.0, zorder=5)
    if not spots:
        return
    by_role: dict[str, list[tuple[float, float]]] = {}
    for s in world.spots.values():
        by_role.setdefault(s.role, []).append(s.xy)
    # one artist per role, not per spot: a ward has fifty spots, a report draws it often
    for role, xys in by_role.items():
        xs, ys = zip(*xys, strict=True)
        ax.plot(xs, ys, "o", ls="", color=ROLE_COLOURS.get(role, "black"), ms=4, zorder=6)
    if names:
        for s in world.spots.values():
            ax.annotate(
                s.name, s.xy, fontsize=6, xytext=(3, 3), textcoords="offset points", zorder=7
            )


def draw_world(world: World, png: Path) -> None:
    """Write a picture of ``world`` to ``png`` (atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    b = world.bounds
    w, h = b[2] - b[0], b[3] - b[1]
    fig, ax = plt.subplots(
        figsize=(max(4.0, min(16.0, w / 2.5 + 2)), max(3.0, min(12.0, h / 2.5 + 2)))
    )
    draw_map(ax, world)
    ax.set_aspect("equal")
    ax.set_xlim(b[0] - 0.5, b[2] + 0.5)
    ax.set_ylim(b[1] - 0.5, b[3] + 0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{world.name}  (spots: blue dock, red task, green waypoint)", fontsize=8)
    png = Path(png)
    if not png.parent.exists():
        raise UserError("the folder does not exist", file=png.parent, field="--png")
    try:
        with atomic_path(png) as tmp:
            fig.savefig(tmp, dpi=130, bbox_inches="tight")
    except OSError as exc:
        raise UserError(f"cannot write: {exc.strerror or exc}", file=png, field="--png") from None
    finally:
        plt.close(fig)
