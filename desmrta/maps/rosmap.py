"""Read ROS map_server maps (a YAML file and its image) into occupancy grids, as Nav2 does.

The rules are those of Nav2's ``nav2_map_server/src/map_io.cpp`` (``loadMapYaml`` and
``loadMapFromFile``), checked against ros-navigation/navigation2 at commit ``000b462d``:

- ``image``, ``resolution``, ``origin`` (``[x, y, yaw]``, exactly three numbers),
  ``negate``, ``occupied_thresh`` and ``free_thresh`` are required; ``mode`` is optional
  (``trinary`` by default; ``trinary``, ``scale`` or ``raw``, in any case). Other keys are
  ignored, as Nav2 ignores them. A relative ``image`` is relative to the YAML's folder.
- A pixel's *shade* is the mean of its red, green and blue channels on a 0–1 scale. In
  ``trinary`` mode an image with an alpha channel averages the alpha (255 = opaque) in as a
  fourth channel: an opaque black RGBA pixel has shade 0.25, not 0. This is Nav2's
  long-standing behaviour (navigation2 issue #4233), kept for compatibility.
- ``p = 1 − shade`` (``negate: 0``) or ``p = shade`` (``negate: 1``).
- ``trinary``: ``p > occupied_thresh`` → 100 (occupied), else ``p < free_thresh`` → 0
  (free), else −1 (unknown). Both comparisons are strict: a pixel exactly at either
  threshold is unknown.
- ``scale``: a pixel that is not fully opaque is unknown; otherwise as ``trinary``, except
  that between the thresholds the value is ``rint((p − free) / (occupied − free) · 100)``.
- ``raw``: ``round(shade · 255)`` if it is within 0–100, else unknown (``negate`` and alpha
  are ignored, as in Nav2).
- The image's first row is the top of the map: grid row 0 is the image's last row, and
  ``origin`` is the lower-left corner of that row's first pixel.

Shades are computed in 16-bit quanta as GraphicsMagick (Q16) gives them to Nav2, so an
8-bit pixel exactly at a threshold falls on the same side as in Nav2. desmrta is stricter
than Nav2 where Nav2 would load nonsense: it refuses thresholds outside 0–1 or with
``free_thresh ≥ occupied_thresh`` (the rule Nav2's map_saver enforces), a ``negate`` other
than 0, 1, true or false, and a non-zero yaw (rotated maps are not supported).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from desmrta.errors import SpecError, UnknownNameError, UserError

FREE = 0
OCCUPIED = 100
UNKNOWN = -1
MODES = ("trinary", "scale", "raw")
QUANTUM = 65535  # the quantum range Nav2 computes shades in (a Q16 GraphicsMagick)
SAVER_UNKNOWN = 205  # the grey map_saver writes for unknown cells
REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")


@dataclass(frozen=True)
class MapMeta:
    """The validated fields of a map_server YAML file.

    Attributes:
        file: the YAML file.
        image: the image file, resolved against the YAML's folder.
        image_field: ``image`` as written in the YAML.
        resolution_m: cell size (metres per pixel).
        origin: ``(x, y, yaw)`` of the lower-left corner of the lower-left pixel (m, m, rad).
        negate: whether white means occupied.
        occupied_thresh: ``p`` above this is occupied.
        free_thresh: ``p`` below this is free.
        mode: ``"trinary"``, ``"scale"`` or ``"raw"``.
        overridden: the thresholds replaced on the command line, with the YAML's values.
    """

    file: Path
    image: Path
    image_field: str
    resolution_m: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str = "trinary"
    overridden: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class Pixels:
    """An image as 16-bit quanta: ``colour`` (rows, cols, 1 or 3) and ``alpha`` (or None).

    Row 0 is the image's first (top) row. One colour channel means grey (r = g = b).
    """

    colour: NDArray[np.float64]
    alpha: NDArray[np.float64] | None
    format: str


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A map_server map as an occupancy grid in ROS's convention.

    Attributes:
        meta: the YAML's fields.
        data: int8 (rows, cols): 0 free, 1–100 occupancy, −1 unknown; row 0 is the bottom of
            the map (``y = origin y``), column 0 its left edge.
        digest: sha256 of the YAML's bytes, the image's bytes and the thresholds used.
        image_format: what the image was read as (``"PGM P5"``, ``"PNG RGBA"``, …).
        saver_unknown_free: pixels of map_saver's unknown grey (205) that came out free
            (a map saved with ``free_thresh: 0.25`` loads its unexplored space as free).
    """

    meta: MapMeta
    data: NDArray[np.int8]
    digest: str
    image_format: str
    saver_unknown_free: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.data.shape[0]), int(self.data.shape[1]))

    def blocked(self, lethal: int = OCCUPIED) -> NDArray[np.bool_]:
        """Cells a robot may not enter: unknown, or occupancy ≥ ``lethal``.

        ``lethal`` plays the part of Nav2's static layer ``lethal_cost_threshold`` (100 by
        default, so with ``trinary_costmap`` the in-between values of ``scale`` and ``raw``
        maps count as free); unknown is always blocked (``track_unknown_space``).
        """
        return (self.data < 0) | (self.data >= lethal)

    def counts(self) -> dict[str, int]:
        """Cells that are free (0), occupied (100), unknown (−1), and in between."""
        d = self.data
        free = int(np.count_nonzero(d == FREE))
        occupied = int(np.count_nonzero(d == OCCUPIED))
        unknown = int(np.count_nonzero(d == UNKNOWN))
        return {
            "free": free,
            "occupied": occupied,
            "unknown": unknown,
            "between": int(d.size) - free - occupied - unknown,
        }


def load_map(
    yaml_file: Path,
    *,
    free_thresh: float | None = None,
    occupied_thresh: float | None = None,
) -> OccupancyMap:
    """Read a map_server YAML and its image into an :class:`OccupancyMap`.

    Args:
        yaml_file: the YAML file.
        free_thresh: replaces the YAML's ``free_thresh`` (e.g. 0.196, so that map_saver's
            unknown grey 205 stays unknown in a map saved with ``free_thresh: 0.25``).
        occupied_thresh: replaces the YAML's ``occupied_thresh``.

    Raises:
        UserError: naming the YAML (or the image) and the field for every bad input.
    """
    meta, raw_yaml = read_map_yaml(
        yaml_file, free_thresh=free_thresh, occupied_thresh=occupied_thresh
    )
    pixels, raw_image = read_image(meta.image, yaml_file=meta.file)
    data = occupancy(pixels, meta)
    grey205 = np.all(pixels.colour == SAVER_UNKNOWN * 257, axis=2)
    if pixels.alpha is not None:
        grey205 &= pixels.alpha == QUANTUM
    saver_unknown_free = int(np.count_nonzero(grey205[::-1] & (data == FREE)))
    digest = hashlib.sha256()
    digest.update(raw_yaml)
    digest.update(raw_image)
    digest.update(repr((meta.free_thresh, meta.occupied_thresh)).encode())
    return OccupancyMap(meta, data, digest.hexdigest(), pixels.format, saver_unknown_free)


def read_map_yaml(
    file: Path,
    *,
    free_thresh: float | None = None,
    occupied_thresh: float | None = None,
) -> tuple[MapMeta, bytes]:
    """Parse and check a map_server YAML file; returns its fields and its bytes."""
    import yaml  # type: ignore[import-untyped]

    file = Path(file)
    try:
        raw = file.read_bytes()
    except FileNotFoundError:
        raise UserError("map file not found", file=file) from None
    except OSError as exc:
        raise UserError(f"cannot read the map file: {exc.strerror}", file=file) from None
    try:
        doc = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f"line {where.line + 1}" if where is not None else None
        reason = getattr(exc, "problem", None) or str(exc)
        raise UserError(f"not valid YAML: {reason}", file=file, field=line) from None
    if not isinstance(doc, dict):
        raise SpecError(
            file=file, field="(top level)", expected="a map_server YAML mapping", found=doc
        )
    for key in REQUIRED:
        if key not in doc:
            raise SpecError(
                file=file,
                field=key,
                expected=_EXPECTED[key],
                found=None,
                hint="map_server requires it",
            )
    image_field = doc["image"]
    if not isinstance(image_field, str) or not image_field.strip():
        raise SpecError(file=file, field="image", expected=_EXPECTED["image"], found=image_field)
    image = Path(image_field)
    if not image.is_absolute():
        image = file.parent / image
    resolution = _number(doc, "resolution", file)
    if not resolution > 0:
        raise SpecError(file=file, field="resolution", expected="a number > 0", found=resolution)
    origin_raw = doc["origin"]
    if not isinstance(origin_raw, list) or len(origin_raw) != 3:
        raise SpecError(
            file=file,
            field="origin",
            expected="[x, y, yaw]: three numbers",
            found=origin_raw,
            hint="map_server needs exactly three",
        )
    origin = []
    for i, v in enumerate(origin_raw):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise SpecError(file=file, field=f"origin[{i}]", expected="a number", found=v)
        origin.append(float(v))
    if origin[2] != 0.0:
        raise SpecError(
            file=file,
            field="origin[2]",
            expected="yaw 0",
            found=origin_raw[2],
            hint="rotated maps are not supported; rotate the image so that yaw is 0",
        )
    negate = doc["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise SpecError(file=file, field="negate", expected=_EXPECTED["negate"], found=negate)
    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str):
        raise SpecError(file=file, field="mode", expected=_EXPECTED["mode"], found=mode)
    if mode.lower() not in MODES:
        raise UnknownNameError("map mode", mode, MODES, file=file, field="mode")
    meta = MapMeta(
        file=file,
        image=image,
        image_field=image_field,
        resolution_m=resolution,
        origin=(origin[0], origin[1], origin[2]),
        negate=bool(negate),
        occupied_thresh=_number(doc, "occupied_thresh", file),
        free_thresh=_number(doc, "free_thresh", file),
        mode=mode.lower(),
    )
    overridden = []
    if free_thresh is not None:
        overridden.append(("free_thresh", meta.free_thresh))
        meta = replace(meta, free_thresh=float(free_thresh))
    if occupied_thresh is not None:
        overridden.append(("occupied_thresh", meta.occupied_thresh))
        meta = replace(meta, occupied_thresh=float(occupied_thresh))
    meta = replace(meta, overridden=tuple(overridden))
    _check_thresholds(meta, {name for name, _ in overridden})
    return meta, raw


_EXPECTED = {
    "image": "the image file's name (relative to the YAML's folder, or absolute)",
    "resolution": "a number > 0 (metres per pixel)",
    "origin": "[x, y, yaw]: three numbers",
    "negate": "0 or 1 (or true / false)",
    "occupied_thresh": "a number from 0 to 1",
    "free_thresh": "a number from 0 to 1",
    "mode": 'one of "trinary", "scale", "raw"',
}


def _number(doc: dict[str, Any], key: str, file: Path) -> float:
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise SpecError(file=file, field=key, expected=_EXPECTED[key], found=v)
    return float(v)


def _check_thresholds(meta: MapMeta, overridden: set[str]) -> None:
    def note(err: UserError, key: str) -> UserError:
        if key in overridden:
            err.annotate(f"from --{key.replace('_', '-')}")
        return err

    for key in ("occupied_thresh", "free_thresh"):
        v = getattr(meta, key)
        if not 0.0 <= v <= 1.0:
            raise note(SpecError(file=meta.file, field=key, expected=_EXPECTED[key], found=v), key)
    if meta.free_thresh >= meta.occupied_thresh:
        key = "free_thresh" if "free_thresh" in overridden else "occupied_thresh"
        raise note(
            SpecError(
                file=meta.file,
                field="free_thresh",
                expected=f"less than occupied_thresh ({meta.occupied_thresh:g})",
                found=meta.free_thresh,
            ),
            key,
        )


def read_image(file: Path, *, yaml_file: Path) -> tuple[Pixels, bytes]:
    """Read a map image: binary or plain PGM/PPM here, anything else with Pillow.

    Errors name the YAML file and its ``image`` field, with the image's path.
    """
    try:
        raw = Path(file).read_bytes()
    except FileNotFoundError:
        raise UserError(
            f"the image file {file} does not exist", file=yaml_file, field="image"
        ) from None
    except OSError as exc:
        raise UserError(
            f"cannot read the image file {file}: {exc.strerror}", file=yaml_file, field="image"
        ) from None
    if raw[:2] in (b"P2", b"P3", b"P5", b"P6"):
        try:
            pixels = _read_pnm(raw)
        except ValueError as exc:
            raise UserError(
                f"{file} is not a valid PGM/PPM image: {exc}", file=yaml_file, field="image"
            ) from None
    else:
        pixels = _read_with_pillow(raw, file, yaml_file)
    if pixels.colour.shape[0] == 0 or pixels.colour.shape[1] == 0:
        raise UserError(f"the image {file} has no pixels", file=yaml_file, field="image")
    return pixels, raw


def _to_quanta(values: NDArray[Any], maxval: int) -> NDArray[np.float64]:
    v = values.astype(np.float64)
    if maxval == QUANTUM:
        return v
    if QUANTUM % maxval == 0:  # 255 and its divisors scale exactly (255 → ×257)
        return v * (QUANTUM // maxval)
    return np.floor(v * QUANTUM / maxval + 0.5)


def _read_pnm(raw: bytes) -> Pixels:
    """A netpbm greyscale (P2 plain, P5 binary) or colour (P3, P6) image."""
    magic = raw[:2].decode()
    pos = 2
    header: list[int] = []
    while len(header) < 3:
        while pos < len(raw) and raw[pos : pos + 1].isspace():
            pos += 1
        if raw[pos : pos + 1] == b"#":
            end = raw.find(b"\n", pos)
            pos = len(raw) if end < 0 else end + 1
            continue
        start = pos
        while pos < len(raw) and raw[pos : pos + 1].isdigit():
            pos += 1
        if start == pos:
            found = "the end of the file" if pos >= len(raw) else repr(raw[pos : pos + 1])
            raise ValueError(f"expected width, height and maxval in the header, found {found}")
        header.append(int(raw[start:pos]))
    width, height, maxval = header
    if width < 1 or height < 1:
        raise ValueError(f"the header gives a size of {width} × {height}")
    if not 1 <= maxval <= QUANTUM:
        raise ValueError(f"maxval {maxval} is outside 1–65535")
    channels = 3 if magic in ("P3", "P6") else 1
    count = width * height * channels
    if magic in ("P5", "P6"):
        if pos >= len(raw) or not raw[pos : pos + 1].isspace():
            raise ValueError("expected one whitespace character after maxval")
        pos += 1
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        need = count * dtype.itemsize
        if len(raw) - pos < need:
            raise ValueError(
                f"the header promises {width} × {height} pixels ({need} bytes), "
                f"the file holds {len(raw) - pos}"
            )
        values = np.frombuffer(raw, dtype=dtype, count=count, offset=pos)
    else:
        body = b"\n".join(line.split(b"#", 1)[0] for line in raw[pos:].split(b"\n"))
        tokens = body.split()
        if len(tokens) < count:
            raise ValueError(f"the header promises {count} samples, the file holds {len(tokens)}")
        try:
            values = np.array([int(t) for t in tokens[:count]], dtype=np.int64)
        except ValueError:
            raise ValueError("a sample is not an integer") from None
    if int(values.max()) > maxval:
        raise ValueError(f"a sample ({int(values.max())}) exceeds maxval {maxval}")
    colour = _to_quanta(values, maxval).reshape(height, width, channels)
    return Pixels(colour, None, f"{'PGM' if channels == 1 else 'PPM'} {magic}")


def _read_with_pillow(raw: bytes, file: Path, yaml_file: Path) -> Pixels:
    import io

    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(raw)) as opened:
            opened.load()
            im = opened.copy()
            fmt = opened.format or "image"
    except UnidentifiedImageError:
        raise UserError(
            f"{file} is not an image desmrta can read (PGM, PPM, PNG, BMP, …)",
            file=yaml_file,
            field="image",
        ) from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise UserError(
            f"cannot read the image {file}: {exc}", file=yaml_file, field="image"
        ) from None
    mode = im.mode
    if mode == "1":
        im, mode = im.convert("L"), "L"
    if mode in ("P", "PA"):
        has_alpha = mode == "PA" or "transparency" in im.info
        mode = "RGBA" if has_alpha else "RGB"
        im = im.convert(mode)
    if mode.startswith("I;16") or mode == "I":
        values = np.asarray(im, dtype=np.int64)
        if values.size and (values.min() < 0 or values.max() > QUANTUM):
            raise UserError(
                f"the 32-bit image {file} has values outside 0–65535",
                file=yaml_file,
                field="image",
            )
        return Pixels(values[:, :, None].astype(np.float64), None, f"{fmt} {mode}")
    if mode not in ("L", "LA", "RGB", "RGBA"):
        mode = "RGBA" if "A" in im.getbands() else "RGB"
        im = im.convert(mode)
    arr = np.asarray(im, dtype=np.uint8)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    has_alpha = mode in ("LA", "RGBA")
    colour = _to_quanta(arr[:, :, :-1] if has_alpha else arr, 255)
    alpha = _to_quanta(arr[:, :, -1], 255) if has_alpha else None
    return Pixels(colour, alpha, f"{fmt} {mode}")


def occupancy(pixels: Pixels, meta: MapMeta) -> NDArray[np.int8]:
    """Nav2's occupancy of every pixel, flipped so that row 0 is the map's bottom row."""
    colour = pixels.colour
    total = colour.sum(axis=2) if colour.shape[2] == 3 else colour[:, :, 0] * 3.0
    n = 3.0
    if meta.mode == "trinary" and pixels.alpha is not None:
        total = total + pixels.alpha
        n = 4.0
    shade = (total / n) / QUANTUM
    p = shade if meta.negate else 1.0 - shade
    occ_th, free_th = meta.occupied_thresh, meta.free_thresh
    out = np.full(shade.shape, UNKNOWN, dtype=np.int8)
    if meta.mode == "raw":
        value = np.floor(shade * 255.0 + 0.5)  # std::round of a non-negative number
        inside = (value >= FREE) & (value <= OCCUPIED)
        out[inside] = value[inside].astype(np.int8)
    else:
        occupied = occ_th < p
        free = ~occupied & (p < free_th)
        out[occupied] = OCCUPIED
        out[free] = FREE
        if meta.mode == "scale":
            between = ~occupied & ~free
            scaled = np.rint((p - free_th) / (occ_th - free_th) * 100.0)
            out[between] = scaled[between].astype(np.int8)
            if pixels.alpha is not None:
                out[pixels.alpha != QUANTUM] = UNKNOWN
    return np.ascontiguousarray(out[::-1])
