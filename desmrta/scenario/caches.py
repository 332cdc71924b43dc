"""What a session keeps between scenarios and runs: worlds, route graphs, distance fields.

A study runs the same few scenarios hundreds of times; a World and a graph are immutable
and a distance field depends only on its grid and goal, so each is built once per session.
The on-disk directory is given here, never read from the environment: the command line (or
:func:`desmrta.api.default_session`) reads ``DESMRTA_CACHE_DIR`` once and passes it down.
"""

from __future__ import annotations

import os
from collections.abc import Hashable, Mapping
from pathlib import Path
from typing import Any

import networkx as nx

from desmrta.maps import navgraph
from desmrta.maps.fields import FieldCache
from desmrta.spec.world import World

#: entries each in-memory cache keeps (the oldest goes first)
CACHE_SIZE = 64


def cache_dir_from_env(environ: Mapping[str, str] = os.environ) -> Path | None:
    """The on-disk cache folder ``DESMRTA_CACHE_DIR`` names (``~/.cache/desmrta`` when unset;
    ``None``, memory only, when set to an empty string)."""
    value = environ.get("DESMRTA_CACHE_DIR")
    if value is None:
        return Path.home() / ".cache" / "desmrta"
    return Path(value) if value else None


class Caches:
    """Worlds by file, route graphs by world and clearance, distance fields by grid and goal.

    Args:
        directory: the on-disk store (fields go to ``directory/fields``), or ``None`` to keep
            everything in memory.
        size: entries kept per in-memory cache of worlds and graphs.
    """

    def __init__(self, directory: Path | str | None = None, *, size: int = CACHE_SIZE):
        self.directory = Path(directory) if directory is not None else None
        self.size = size
        self.fields = FieldCache(directory=self.directory)
        self._worlds: dict[Hashable, World] = {}
        self._graphs: dict[tuple[str, float], nx.Graph] = {}

    def world(self, key: Hashable | None) -> World | None:
        """The world loaded under ``key`` (``None``: a file that cannot be keyed)."""
        return self._worlds.get(key) if key is not None else None

    def remember_world(self, key: Hashable | None, world: World) -> None:
        if key is not None:
            _remember(self._worlds, key, world, self.size)

    def graph(self, world: World, clearance_m: float) -> nx.Graph:
        """The world's navigation graph for people keeping ``clearance_m`` from the walls."""
        key = (world.content_hash, clearance_m)
        graph = self._graphs.get(key) if world.content_hash else None
        if graph is None:
            graph = navgraph.build_graph(world, clearance_m)
            if world.content_hash:
                _remember(self._graphs, key, graph, self.size)
        return graph


def _remember(cache: dict[Any, Any], key: Any, value: Any, size: int) -> None:
    if len(cache) >= size:
        cache.pop(next(iter(cache)))
    cache[key] = value
