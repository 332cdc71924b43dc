"""The world loader check: ``can_load`` says no to what is not its, ``load`` errors are user
errors naming the file, and an example loads."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from desmrta.errors import UserError
from desmrta.spec.world import World
from desmrta.testing.base import Subject

_SUFFIXES = ("", ".geojson", ".json", ".yaml", ".yml", ".toml", ".png", ".pgm", ".xml", ".txt")


def check_world_loader(
    loader: Any,
    name: str = "loader-under-check",
    *,
    example: str | Path | None = None,
    provider: str = "",
) -> None:
    """Check a :class:`~desmrta.interfaces.WorldLoader`.

    Verifies that ``Params`` is None (loaders take no parameters); that ``can_load``
    answers a bool without raising for a missing path, an empty folder and files of common
    map suffixes, and is False for the empty folder and a file of an unknown suffix; that
    every such path it accepts (garbage, empty or missing) makes ``load`` raise
    :class:`~desmrta.errors.UserError` naming the file; and, given ``example`` (a map it
    reads), that it is accepted and loads to a World with free space and a content hash,
    the same hash twice. Garbage is also tried with the example's suffix.

    Raises:
        ConformanceError: the first thing that failed.
    """
    s = Subject("world loader", name, provider)
    if not hasattr(loader, "Params"):
        s.fail("has no Params attribute (world loaders have Params = None)")
    if loader.Params is not None:
        s.fail(f"Params is {loader.Params!r}: world loaders take no parameters (Params = None)")
    can_load = s.method(loader, "can_load", "the loader")
    load = s.method(loader, "load", "the loader")

    def accepts(path: Path) -> bool:
        answer = s.call(f"can_load({path.name!r})", can_load, path)
        if not isinstance(answer, bool | np.bool_):
            s.fail(f"can_load({path.name!r}) returned {type(answer).__name__}: expected a bool")
        return bool(answer)

    suffixes = list(_SUFFIXES)
    if example is not None and Path(example).suffix not in suffixes:
        suffixes.append(Path(example).suffix)
    with tempfile.TemporaryDirectory(prefix="desmrta-check-") as tmp:
        root = Path(tmp)
        empty_dir = root / "empty-folder"
        empty_dir.mkdir()
        if accepts(empty_dir):
            s.fail("can_load() accepts an empty folder")
        odd = root / "notes.desmrta-not-a-map"
        odd.write_bytes(b"\x00\xff not a map")
        if accepts(odd):
            s.fail(f"can_load() accepts {odd.name}, a file of an unknown suffix")
        candidates = []
        for suffix in suffixes:
            garbage = root / f"garbage{suffix}"
            garbage.write_bytes(b"\x00\xff{[ not a map ]\n: -\n")
            empty = root / f"empty{suffix}"
            empty.write_bytes(b"")
            candidates += [garbage, empty, root / f"missing{suffix}"]
        for path in candidates:
            if not accepts(path):
                continue
            try:
                load(path)
            except UserError as exc:
                if path.name not in str(exc):
                    s.fail(
                        f"load({path.name!r}) raised a UserError that does not name the file: {exc}"
                    )
                continue
            except Exception as exc:
                s.fail(
                    f"load({path.name!r}) raised {type(exc).__name__}: {exc}; expected "
                    "desmrta.errors.UserError naming the file and the field"
                )
            s.fail(
                f"load({path.name!r}) of a broken or missing map returned instead of "
                "raising desmrta.errors.UserError"
            )
    if example is not None:
        path = Path(example)
        if not accepts(path):
            s.fail(f"can_load({str(path)!r}) is False for the example it should read")
        worlds = [s.call(f"load({str(path)!r})", load, path) for _ in range(2)]
        for world in worlds:
            if not isinstance(world, World):
                s.fail(f"load() returned {type(world).__name__}: expected desmrta.spec.world.World")
            if world.free.is_empty or world.free.area <= 0:
                s.fail(f"load({str(path)!r}) gave a world without free space")
            if not world.content_hash:
                s.fail("load() gave a world without content_hash (navigation caches need it)")
        if worlds[0].content_hash != worlds[1].content_hash:
            s.fail("two loads of one file gave different content hashes")
