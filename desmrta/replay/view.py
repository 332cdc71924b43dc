"""The picture a replay draws on: its pixel size, world-to-pixel transform, map and colours.

Every renderer (matplotlib's GIF/MP4 writers, the HTML page's canvas) uses the same
:class:`Layout`, so a point is at the same pixel in each: a header band of
:data:`HEADER_PX` on top (the time and the run, then the robots' colours), then the map at
``scale`` pixels per metre, centred in at least :data:`MIN_WIDTH_PX`, then a footer band of
:data:`FOOTER_PX` (the scale bar and the legend).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from typing import Any

from desmrta.spec.world import World

HEADER_PX = 44
#: the header's two rows, from the top
HEADER_ROWS_PX = (14, 32)
#: a band under the map: the scale bar, then the legend in three rows
FOOTER_PX = 48
FOOTER_ROWS_PX = (10, 24, 38)
#: the legend's columns start after the scale bar's room
LEGEND_X_PX = 130
#: narrow maps are padded (with the wall colour) so the header's text fits
MIN_WIDTH_PX = 560
MARGIN_M = 0.3
DPI = 100
# tab10 without its red, which marks people's social areas
ROBOT_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#bcbd22",
    "#7f7f7f",
)
SOCIAL_COLOUR = "#d62728"
PERSON_COLOUR = "#222222"
FREE_TASK_COLOUR = "#bbbbbb"
WAIT_COLOUR = "#d62728"
HALT_COLOUR = "#555555"


def robot_colour(index: int) -> str:
    return ROBOT_COLOURS[index % len(ROBOT_COLOURS)]


@dataclass(frozen=True)
class Layout:
    """Pixel geometry of a replay.

    Attributes:
        x0, y1: the world coordinates of the map's top-left pixel corner.
        scale: pixels per metre.
        width, map_height: the map's size in pixels (both even, as video encoders want).
    """

    x0: float
    y1: float
    scale: float
    width: int
    map_height: int

    @property
    def height(self) -> int:
        return self.map_height + HEADER_PX + FOOTER_PX

    @property
    def x1(self) -> float:
        return self.x0 + self.width / self.scale

    @property
    def y0(self) -> float:
        return self.y1 - self.map_height / self.scale

    def transform(self) -> dict[str, Any]:
        """What the HTML page needs: ``px = (x - x0)·s``, ``py = header + (y1 - y)·s``."""
        return {
            "x0": self.x0,
            "y1": self.y1,
            "s": self.scale,
            "header": HEADER_PX,
            "rows": list(HEADER_ROWS_PX),
            "footer": HEADER_PX + self.map_height,
            "footer_rows": list(FOOTER_ROWS_PX),
            "legend_x": LEGEND_X_PX,
            "width": self.width,
            "height": self.height,
        }


def layout_for(world: World, size_px: int) -> Layout:
    """The layout whose map's longer side is about ``size_px`` pixels."""
    b = world.bounds
    w = b[2] - b[0] + 2 * MARGIN_M
    h = b[3] - b[1] + 2 * MARGIN_M
    scale = size_px / max(w, h)
    width = max(MIN_WIDTH_PX, 2 * math.ceil(w * scale / 2))
    height = 2 * max(1, math.ceil(h * scale / 2))
    # centre the map in the rounded-up picture
    x0 = (b[0] + b[2]) / 2 - width / scale / 2
    y1 = (b[1] + b[3]) / 2 + height / scale / 2
    return Layout(x0, y1, scale, width, height)


def new_figure(layout: Layout, *, header: bool = True) -> Any:
    """A figure of exactly the layout's pixels (or only its map's, without ``header``: the
    header and the footer)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    height = layout.height if header else layout.map_height
    fig = Figure(figsize=(layout.width / DPI, height / DPI), dpi=DPI, facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def map_axes(fig: Any, world: World, layout: Layout, *, header: bool = True) -> Any:
    """Axes filling the map area of ``fig`` exactly, in metres, with ``world`` drawn."""
    from desmrta.maps.draw import draw_map

    bottom = FOOTER_PX / layout.height if header else 0.0
    top = layout.map_height / layout.height if header else 1.0
    ax = fig.add_axes((0.0, bottom, 1.0, top))
    # no ticks or frame, but keep the axes' face: it is the wall colour around the map
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)
    draw_map(ax, world, spots=False)
    ax.set_xlim(layout.x0, layout.x1)
    ax.set_ylim(layout.y0, layout.y1)
    return ax


def map_png(world: World, layout: Layout) -> bytes:
    """The map alone (no header), ``width`` × ``map_height`` pixels, as PNG bytes."""
    fig = new_figure(layout, header=False)
    map_axes(fig, world, layout, header=False)
    buf = io.BytesIO()
    # no Software tag: the page must not name any web address, even inside its image
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


_BAR_STEPS_M = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)


def scale_bar_m(layout: Layout) -> float:
    """A round length [m] for the scale bar: the longest step up to a sixth of the map."""
    target = layout.width / layout.scale / 6.0
    fits = [m for m in _BAR_STEPS_M if m <= target]
    return fits[-1] if fits else _BAR_STEPS_M[0]


#: the legend's entries, as both renderers draw them (in the footer, three to a column)
LEGEND = (
    ("trail", "driven path"),
    ("ahead", "path ahead"),
    ("person", "person, σ disc"),
    ("track", "predicted track, 1σ"),
    ("task", "task (holder's colour)"),
    ("wait", "waiting"),
    ("halt", "halted (safety)"),
)
