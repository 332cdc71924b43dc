"""ROS map_server maps: Nav2's pixel rules, the polygonised world, the importer and its errors.

Every format case is a tiny synthetic image written in ``tmp_path`` with known pixels. The
expected occupancies follow nav2_map_server's ``loadMapFromFile``: for an 8-bit grey pixel
``v`` the shade is ``v·257 / 65535`` (GraphicsMagick's 16-bit quantum), ``p = 1 − shade``
(or ``shade`` with ``negate``), and both threshold comparisons are strict.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from PIL import Image
from shapely.geometry import box

from desmrta.api import run_scenario
from desmrta.cli.main import cli
from desmrta.maps.polygonise import cell_union, free_space_cells, map_geometry
from desmrta.maps.rosmap import load_map

ROOT = Path(__file__).resolve().parents[1]
HOSPITAL = ROOT / "worlds" / "aws-hospital"
TB3 = ROOT / "worlds" / "turtlebot3-world"
SHARED = ROOT.parent / "shared" / "data" / "rosmaps"
STRATEGIES = ("greedy", "non-adaptive", "arbr", "periodic", "event-only")
U = -1  # unknown


# --- helpers ------------------------------------------------------------------------------


def write_pgm(path: Path, rows: list[list[int]], *, maxval: int = 255, plain: bool = False) -> Path:
    """A PGM with ``rows`` as given (the first row is the image's top)."""
    arr = np.asarray(rows)
    h, w = arr.shape
    if plain:
        body = "\n".join(" ".join(str(v) for v in row) for row in rows)
        path.write_bytes(f"P2\n# a comment\n{w} {h}\n{maxval}\n{body}\n".encode())
    else:
        dtype = ">u2" if maxval > 255 else np.uint8
        path.write_bytes(f"P5\n{w} {h}\n{maxval}\n".encode() + arr.astype(dtype).tobytes())
    return path


def write_yaml(folder: Path, image: str, name: str = "map.yaml", **fields: Any) -> Path:
    meta: dict[str, Any] = {
        "image": image,
        "resolution": 0.5,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    meta.update(fields)
    lines = []
    for key, value in meta.items():
        if value is None:
            continue
        lines.append(f"{key}: {json.dumps(value) if not isinstance(value, str) else value}")
    path = folder / name
    path.write_text("\n".join(lines) + "\n")
    return path


def grid(tmp_path: Path, rows: list[list[int]], **fields: Any) -> np.ndarray:
    """The occupancy of a grey 8-bit PGM, as a list of rows from the map's bottom up."""
    write_pgm(tmp_path / "map.pgm", rows)
    return load_map(write_yaml(tmp_path, "map.pgm", **fields)).data


def p_of(v: int) -> float:
    """Nav2's p of an 8-bit grey pixel, computed the way its code does."""
    return 1.0 - (v * 257) / 65535


def invoke(*args: str | Path) -> Any:
    return CliRunner().invoke(cli, [str(a) for a in args])


# --- Nav2's pixel rules -------------------------------------------------------------------


def test_trinary_flips_rows_so_the_first_image_row_is_the_top(tmp_path: Path) -> None:
    rows = [[0, 254, 205], [255, 128, 100]]  # top row, then bottom row
    data = grid(tmp_path, rows)
    # p: 0 → 1.0 occupied, 254 → 0.004 free, 205 → 0.196078… (not < 0.196) unknown,
    # 255 → 0 free, 128 → 0.498 unknown, 100 → 0.608 unknown
    assert data.tolist() == [[0, U, U], [100, 0, U]]


def test_negate_makes_white_occupied(tmp_path: Path) -> None:
    data = grid(tmp_path, [[0, 254, 205], [255, 128, 100]], negate=1)
    # p = shade: 0 free, 254 / 205 / 255 occupied, 128 (0.502) and 100 (0.392) unknown
    assert data.tolist() == [[100, U, U], [0, 100, 100]]


def test_negate_accepts_true_and_false(tmp_path: Path) -> None:
    assert grid(tmp_path, [[0]], negate=True).tolist() == [[0]]
    assert grid(tmp_path, [[0]], negate=False).tolist() == [[100]]


def test_a_pixel_exactly_at_a_threshold_is_unknown(tmp_path: Path) -> None:
    # occupied_thresh = p(51) exactly: 51 is not above it (unknown), 50 is (occupied);
    # free_thresh = p(204) exactly: 204 is not below it (unknown), 205 is (free)
    data = grid(tmp_path, [[50, 51, 204, 205]], occupied_thresh=p_of(51), free_thresh=p_of(204))
    assert data.tolist() == [[100, U, U, 0]]


def test_thresholds_at_their_bounds(tmp_path: Path) -> None:
    # p of black is exactly 1.0 and p of white exactly 0.0: with the thresholds at 1 and 0
    # neither passes a strict comparison, so everything is unknown
    data = grid(tmp_path, [[0, 255, 128]], occupied_thresh=1.0, free_thresh=0.0)
    assert data.tolist() == [[U, U, U]]
    data = grid(tmp_path, [[0, 255]], occupied_thresh=0.999, free_thresh=0.001)
    assert data.tolist() == [[100, 0]]


def test_mode_is_trinary_by_default_and_any_case(tmp_path: Path) -> None:
    rows = [[0, 254, 128]]
    assert grid(tmp_path, rows, mode=None).tolist() == grid(tmp_path, rows, mode="TriNary").tolist()


def test_scale_mode_scales_between_the_thresholds(tmp_path: Path) -> None:
    rows = [[60, 128, 150, 200, 255]]
    data = grid(tmp_path, rows, mode="scale", occupied_thresh=0.65, free_thresh=0.25)
    expected = [
        100,  # p 0.765 > 0.65
        round((p_of(128) - 0.25) / 0.4 * 100),  # 62
        round((p_of(150) - 0.25) / 0.4 * 100),  # 40
        0,  # p 0.216 < 0.25
        0,
    ]
    assert data.tolist() == [expected]
    assert expected[1:3] == [62, 40]


def test_raw_mode_keeps_values_up_to_100_and_ignores_negate(tmp_path: Path) -> None:
    rows = [[0, 50, 100, 101, 255]]
    for negate in (0, 1):
        assert grid(tmp_path, rows, mode="raw", negate=negate).tolist() == [[0, 50, 100, U, U]]


def test_plain_and_16_bit_pgm_read_like_8_bit(tmp_path: Path) -> None:
    rows = [[0, 254, 205], [255, 128, 100]]
    want = grid(tmp_path, rows)
    write_pgm(tmp_path / "plain.pgm", rows, plain=True)
    assert load_map(write_yaml(tmp_path, "plain.pgm")).data.tolist() == want.tolist()
    write_pgm(tmp_path / "wide.pgm", [[v * 257 for v in r] for r in rows], maxval=65535)
    assert load_map(write_yaml(tmp_path, "wide.pgm")).data.tolist() == want.tolist()


def test_grey_and_palette_png_read_like_pgm(tmp_path: Path) -> None:
    rows = [[0, 254, 205], [255, 128, 100]]
    want = grid(tmp_path, rows)
    Image.fromarray(np.asarray(rows, dtype=np.uint8), "L").save(tmp_path / "grey.png")
    assert load_map(write_yaml(tmp_path, "grey.png")).data.tolist() == want.tolist()
    Image.fromarray(np.asarray(rows, dtype=np.uint8), "L").convert("P").save(tmp_path / "p.png")
    assert load_map(write_yaml(tmp_path, "p.png")).data.tolist() == want.tolist()
    rgb = np.repeat(np.asarray(rows, dtype=np.uint8)[:, :, None], 3, axis=2)
    Image.fromarray(rgb, "RGB").save(tmp_path / "rgb.png")
    assert load_map(write_yaml(tmp_path, "rgb.png")).data.tolist() == want.tolist()


def rgba_png(tmp_path: Path, pixels: list[tuple[int, int, int, int]]) -> str:
    arr = np.asarray([pixels], dtype=np.uint8)
    Image.fromarray(arr, "RGBA").save(tmp_path / "alpha.png")
    return "alpha.png"


def test_png_alpha_is_averaged_in_as_a_fourth_channel_in_trinary(tmp_path: Path) -> None:
    pixels = [
        (0, 0, 0, 255),  # opaque black: shade (0+0+0+255)/4 = 0.25, p 0.75 → occupied
        (255, 255, 255, 255),  # opaque white: p 0 → free
        (255, 255, 255, 0),  # transparent white: shade 0.75, p 0.25 → unknown
        (0, 0, 0, 0),  # transparent black: p 1 → occupied
        (205, 205, 205, 255),  # opaque map_saver grey: p 0.147 → free (Nav2's quirk)
    ]
    image = rgba_png(tmp_path, pixels)
    assert load_map(write_yaml(tmp_path, image)).data.tolist() == [[100, 0, U, 100, 0]]
    # navigation2 issue #4233: with occupied_thresh 0.9 opaque black is no longer occupied
    data = load_map(write_yaml(tmp_path, image, occupied_thresh=0.9)).data
    assert data.tolist()[0][0] == U


def test_png_alpha_in_scale_mode_makes_any_transparency_unknown(tmp_path: Path) -> None:
    pixels = [(0, 0, 0, 255), (0, 0, 0, 254), (255, 255, 255, 255), (255, 255, 255, 0)]
    image = rgba_png(tmp_path, pixels)
    data = load_map(write_yaml(tmp_path, image, mode="scale")).data
    assert data.tolist() == [[100, U, 0, U]]


def test_png_alpha_is_ignored_in_raw_mode(tmp_path: Path) -> None:
    image = rgba_png(tmp_path, [(40, 40, 40, 0), (40, 40, 40, 255)])
    assert load_map(write_yaml(tmp_path, image, mode="raw")).data.tolist() == [[40, 40]]


def test_a_relative_image_is_found_next_to_the_yaml(tmp_path: Path) -> None:
    (tmp_path / "maps").mkdir()
    write_pgm(tmp_path / "maps" / "m.pgm", [[0]])
    absolute = write_yaml(tmp_path, str(tmp_path / "maps" / "m.pgm"), name="abs.yaml")
    relative = write_yaml(tmp_path / "maps", "m.pgm", name="rel.yaml")
    assert load_map(absolute).data.tolist() == load_map(relative).data.tolist() == [[100]]


# --- geometry: origin, flip, polygonisation ------------------------------------------------


def test_origin_is_the_lower_left_corner_of_the_last_image_row(tmp_path: Path) -> None:
    # a 4 × 3 image, all walls but one free pixel at the image's top-left and one at its
    # bottom-right; resolution 0.5, origin (2, -1)
    rows = [[254, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 254]]
    write_pgm(tmp_path / "m.pgm", rows)
    occ = load_map(write_yaml(tmp_path, "m.pgm", origin=[2.0, -1.0, 0.0]))
    extent, free, walls = map_geometry(occ)
    assert extent.equals(box(2.0, -1.0, 3.5, 1.0))
    top_left = box(2.0, 0.5, 2.5, 1.0)  # image row 0 is the top of the map
    bottom_right = box(3.0, -1.0, 3.5, -0.5)
    assert free.symmetric_difference(top_left.union(bottom_right)).area == pytest.approx(0.0)
    assert walls.union(free).equals(extent)
    assert walls.intersection(free).area == pytest.approx(0.0)


def test_the_rosmap_loader_reads_a_yaml_directly(tmp_path: Path) -> None:
    rows = [[0] * 6] + [[0] + [254] * 4 + [0]] * 3 + [[0] * 6]
    write_pgm(tmp_path / "m.pgm", rows)
    yaml_file = write_yaml(tmp_path, "m.pgm", origin=[-1.0, -1.0, 0])
    result = invoke("world", "show", yaml_file)
    assert result.exit_code == 0, result.output
    assert "map: 2.00 × 1.50 m, free area 3.0 m²" in result.output


def test_cell_union_is_exact_and_simplification_stays_within_half_a_cell() -> None:
    rng = np.random.default_rng(7)
    mask = rng.random((40, 50)) < 0.6
    exact = cell_union(mask)
    assert exact.area == pytest.approx(float(mask.sum()))
    coords = shapely.get_coordinates(exact)
    assert np.array_equal(coords, np.round(coords))  # every vertex on the cell lattice
    simple = free_space_cells(mask, 0.5)
    assert simple.is_valid
    assert shapely.hausdorff_distance(exact.boundary, simple.boundary) <= 0.5 + 1e-9


def test_islands_and_specks_can_be_dropped() -> None:
    mask = np.zeros((10, 10), dtype=bool)
    mask[1:9, 1:6] = True  # a 5 × 8 room…
    mask[4, 3] = False  # …with a one-cell speck in it
    mask[2, 8] = True  # and a one-cell island outside
    faithful = free_space_cells(mask, 0.0)
    assert faithful.area == pytest.approx(40.0)
    assert len(faithful.geoms) == 2
    cleaned = free_space_cells(mask, 0.0, min_island_cells=2, min_hole_cells=2)
    assert cleaned.area == pytest.approx(40.0) and cleaned.geom_type == "Polygon"
    assert not cleaned.interiors


# --- the importer ---------------------------------------------------------------------------


def small_map(tmp_path: Path, **fields: Any) -> Path:
    """A 4 m × 3 m room (0.1 m cells) with walls round it and a pillar in the middle."""
    img = np.full((30, 40), 254, dtype=np.uint8)
    img[:2, :] = img[-2:, :] = img[:, :2] = img[:, -2:] = 0
    img[13:17, 18:22] = 0
    write_pgm(tmp_path / "room.pgm", img.tolist())
    fields.setdefault("resolution", 0.1)
    return write_yaml(tmp_path, "room.pgm", name="room.yaml", **fields)


def test_import_writes_a_world_folder_that_loads(tmp_path: Path) -> None:
    yaml_file = small_map(tmp_path)
    spots = tmp_path / "spots.toml"
    spots.write_text(
        '[spots]\ndock = { xy = [0.6, 0.6], role = "dock" }\nbox = { xy = [3.4, 2.4] }\n'
    )
    out = tmp_path / "room-world"
    result = invoke("world", "import-ros", yaml_file, "--out", out, "--spots", spots)
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [
        "map.geojson",
        "room.pgm",
        "room.yaml",
        "spots.toml",
        "world.toml",
    ]
    assert (out / "room.yaml").read_bytes() == yaml_file.read_bytes()
    assert (out / "room.pgm").read_bytes() == (tmp_path / "room.pgm").read_bytes()
    data = json.loads((out / "map.geojson").read_text())
    kinds = [f["properties"]["kind"] for f in data["features"]]
    assert kinds[0] == "boundary" and set(kinds) == {"boundary", "wall", "spot"}
    shown = invoke("world", "show", out)
    assert shown.exit_code == 0, shown.output
    # the free area is the free cells: 36 × 26 cells less the 4 × 4 pillar, 0.01 m² each
    assert "free area 9.2 m², 0 room(s), 0 door(s), 2 spot(s)" in shown.output
    assert "dock" in shown.output and "box" in shown.output
    toml = (out / "world.toml").read_text()
    assert (
        'command = "desmrta world import-ros room.yaml --out . --force --spots spots.toml"' in toml
    )
    assert "free = 920" in toml and "occupied = 280" in toml


def test_reimporting_in_place_with_force_reproduces_the_folder(tmp_path: Path) -> None:
    out = tmp_path / "w"
    first = invoke("world", "import-ros", small_map(tmp_path), "--out", out)
    assert first.exit_code == 0, first.output
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    again = invoke("world", "import-ros", out / "room.yaml", "--out", out, "--force")
    assert again.exit_code == 0, again.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_thresholds_can_be_overridden_and_the_saver_grey_is_warned_about(tmp_path: Path) -> None:
    img = [[254, 254, 205, 205]] * 4
    write_pgm(tmp_path / "g.pgm", img)
    yaml_file = write_yaml(tmp_path, "g.pgm", free_thresh=0.25)
    result = invoke("world", "import-ros", yaml_file, "--out", tmp_path / "a")
    assert result.exit_code == 0, result.output
    assert "warning: 8 pixel(s) have the grey 205" in result.output
    assert "--free-thresh 0.196" in result.output
    result = invoke(
        "world", "import-ros", yaml_file, "--out", tmp_path / "b", "--free-thresh", "0.196"
    )
    assert result.exit_code == 0, result.output
    assert "warning" not in result.output
    toml = (tmp_path / "b" / "world.toml").read_text()
    assert "free_thresh = 0.196" in toml and "yaml_values = { free_thresh = 0.25 }" in toml


# --- bad input: exit 2, the file and the field, nothing written ------------------------------

BAD = [
    # (id, yaml fields, image content or None for a good image, expected fragments)
    ("missing-field", {"resolution": None}, None, ("resolution", "expected a number > 0")),
    ("zero-resolution", {"resolution": 0}, None, ("resolution", "found 0")),
    ("origin-length", {"origin": [0, 0]}, None, ("origin", "three numbers, found [0, 0]")),
    ("origin-yaw", {"origin": [0, 0, 0.5]}, None, ("origin[2]", "expected yaw 0", "rotated")),
    ("origin-type", {"origin": [0, "a", 0]}, None, ("origin[1]", "expected a number")),
    ("occupied-above-1", {"occupied_thresh": 1.5}, None, ("occupied_thresh", "from 0 to 1")),
    ("free-below-0", {"free_thresh": -0.1}, None, ("free_thresh", "from 0 to 1")),
    (
        "free-above-occupied",
        {"free_thresh": 0.7, "occupied_thresh": 0.65},
        None,
        ("free_thresh", "less than occupied_thresh (0.65), found 0.7"),
    ),
    (
        "free-equals-occupied",
        {"free_thresh": 0.5, "occupied_thresh": 0.5},
        None,
        ("free_thresh", "less than occupied_thresh"),
    ),
    ("threshold-string", {"free_thresh": "low"}, None, ("free_thresh", "found 'low'")),
    (
        "unknown-mode",
        {"mode": "trinery"},
        None,
        ("mode", "unknown map mode 'trinery'; did you mean 'trinary'?"),
    ),
    ("bad-negate", {"negate": 2}, None, ("negate", "0 or 1 (or true / false), found 2")),
    ("missing-image", {"image": "nowhere.pgm"}, None, ("image", "nowhere.pgm does not exist")),
    ("non-image", {}, b"this is not an image\n", ("image", "is not an image")),
    (
        "truncated-pgm",
        {},
        b"P5\n10 10\n255\n\x00\x00",
        ("image", "not a valid PGM/PPM", "promises"),
    ),
    ("bad-pgm-header", {}, b"P5\n10 x\n255\n", ("image", "not a valid PGM/PPM", "header")),
    ("all-walls", {}, b"P5\n2 2\n255\n\x00\x00\x00\x00", ("no free cell",)),
]


@pytest.mark.parametrize(
    ("fields", "image", "expected"), [c[1:] for c in BAD], ids=[c[0] for c in BAD]
)
def test_bad_map_is_exit_2_naming_file_and_field(
    tmp_path: Path, fields: dict[str, Any], image: bytes | None, expected: tuple[str, ...]
) -> None:
    if image is None:
        small_map(tmp_path)
    else:
        (tmp_path / "room.pgm").write_bytes(image)
    base = {"image": "room.pgm", "resolution": 0.1}
    base.update(fields)
    yaml_file = write_yaml(tmp_path, name="room.yaml", **base)
    out = tmp_path / "out"
    result = invoke("world", "import-ros", yaml_file, "--out", out)
    assert result.exit_code == 2, result.output
    message = result.output.strip()
    assert message.startswith(f"error: {yaml_file}"), message
    assert message.count("\n") == 0, message
    for fragment in expected:
        assert fragment in message
    field = expected[0]
    if field != "no free cell":
        assert f"{yaml_file}: {field}: " in message
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_missing_and_unparsable_yaml(tmp_path: Path) -> None:
    missing = tmp_path / "none.yaml"
    result = invoke("world", "import-ros", missing, "--out", tmp_path / "out")
    assert result.exit_code == 2
    assert f"error: {missing}: map file not found" in result.output
    broken = tmp_path / "broken.yaml"
    broken.write_text("image: [unclosed\n")
    result = invoke("world", "import-ros", broken, "--out", tmp_path / "out")
    assert result.exit_code == 2
    assert f"error: {broken}: line " in result.output and "not valid YAML" in result.output
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n- 2\n")
    result = invoke("world", "import-ros", listed, "--out", tmp_path / "out")
    assert result.exit_code == 2 and "expected a map_server YAML mapping" in result.output
    assert not (tmp_path / "out").exists()


def test_an_overridden_threshold_is_blamed_on_the_flag(tmp_path: Path) -> None:
    yaml_file = small_map(tmp_path)
    result = invoke(
        "world", "import-ros", yaml_file, "--out", tmp_path / "o", "--free-thresh", "0.9"
    )
    assert result.exit_code == 2
    assert f"{yaml_file}: free_thresh: expected less than occupied_thresh" in result.output
    assert "(from --free-thresh)" in result.output
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("spots", "field", "fragment"),
    [
        ("[spots]\nx = { xy = [2.0, 1.5] }\n", "spots.x.xy", "a point in the map's free space"),
        ('[spots]\nx = { xy = [0.6, 0.6], rol = "dock" }\n', "spots.x.rol", "did you mean 'role'"),
        ('[spots]\nx = { xy = [0.6, 0.6], role = "dok" }\n', "spots.x.role", "did you mean 'dock'"),
        ("[spots]\nx = { xy = [0.6] }\n", "spots.x.xy", "[x, y] in metres, found [0.6]"),
        ("[spot]\n", "spot", "unknown key 'spot'; did you mean 'spots'?"),
    ],
)
def test_bad_spots_file(tmp_path: Path, spots: str, field: str, fragment: str) -> None:
    file = tmp_path / "spots.toml"
    file.write_text(spots)
    out = tmp_path / "out"
    result = invoke("world", "import-ros", small_map(tmp_path), "--out", out, "--spots", file)
    assert result.exit_code == 2, result.output
    assert f"error: {file}: {field}: " in result.output and fragment in result.output
    assert not out.exists()


def test_out_must_be_empty_unless_forced(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    result = invoke("world", "import-ros", small_map(tmp_path), "--out", out)
    assert result.exit_code == 2 and "--out: " in result.output and "--force" in result.output
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    result = invoke("world", "import-ros", small_map(tmp_path), "--out", out, "--force")
    assert result.exit_code == 0, result.output
    assert (out / "keep.txt").read_text() == "mine" and (out / "map.geojson").exists()
    file = tmp_path / "a-file"
    file.write_text("")
    result = invoke("world", "import-ros", small_map(tmp_path), "--out", file)
    assert result.exit_code == 2 and "--out: expected a folder" in result.output


def test_bad_input_as_a_real_subprocess(tmp_path: Path) -> None:
    yaml_file = small_map(tmp_path, origin=[0, 0])
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "desmrta",
            "world",
            "import-ros",
            str(yaml_file),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"error: {yaml_file}: origin: expected [x, y, yaw]: three numbers, found [0, 0]; "
        "map_server needs exactly three"
    )
    assert "Traceback" not in proc.stderr and not (tmp_path / "o").exists()


# --- the shipped worlds ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("world", "yaml_name", "flags"),
    [
        (HOSPITAL, "hospital.yaml", ("--free-thresh", "0.196")),
        (TB3, "turtlebot3_world.yaml", ()),
    ],
    ids=["aws-hospital", "turtlebot3-world"],
)
def test_shipped_worlds_are_what_the_importer_writes(
    tmp_path: Path, world: Path, yaml_name: str, flags: tuple[str, ...]
) -> None:
    out = tmp_path / world.name
    result = invoke(
        "world",
        "import-ros",
        world / yaml_name,
        "--out",
        out,
        "--spots",
        world / "spots.toml",
        *flags,
    )
    assert result.exit_code == 0, result.output
    for name in ("map.geojson", "world.toml", yaml_name, "spots.toml"):
        assert (out / name).read_bytes() == (world / name).read_bytes(), name


@pytest.mark.parametrize(
    ("world", "name"),
    [(HOSPITAL, "hospital"), (TB3, "turtlebot3_world")],
    ids=["aws-hospital", "turtlebot3-world"],
)
def test_shipped_copies_are_the_shared_maps_byte_for_byte(world: Path, name: str) -> None:
    source = SHARED / name
    if not source.exists():
        pytest.skip(f"{source} is not here")
    for suffix in (".yaml", ".pgm"):
        mine = hashlib.sha256((world / f"{name}{suffix}").read_bytes()).hexdigest()
        theirs = hashlib.sha256((source / f"{name}{suffix}").read_bytes()).hexdigest()
        assert mine == theirs


def all_done(record: dict[str, Any]) -> bool:
    return bool(record["finished"]) and all(t["done"] for t in record["tasks"])


def test_turtlebot3_patrol_finishes_every_task() -> None:
    record = dict(run_scenario(TB3 / "patrol.toml").record)
    assert all_done(record), record["tasks"]


def test_a_scenario_on_the_raw_turtlebot3_yaml_runs(tmp_path: Path) -> None:
    scenario = tmp_path / "raw.toml"
    scenario.write_text(
        f'world = "{TB3 / "turtlebot3_world.yaml"}"\n'
        "time_limit_s = 200.0\n"
        "[navigation]\nrobot_radius_m = 0.105\n"
        '[[robots]]\nid = "r1"\nstart = [-0.55, -2.2]\nspeed_mps = 0.22\n'
        '[[tasks]]\nid = "t1"\nlocation = [0.55, 0.55]\n'
        '[[tasks]]\nid = "t2"\nlocation = [-1.85, 0.0]\n'
    )
    record = dict(run_scenario(scenario).record)
    assert all_done(record), record["tasks"]


def test_a_short_round_in_the_hospital_finishes(tmp_path: Path) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(
        f'world = "{HOSPITAL}"\n'
        "time_limit_s = 300.0\n"
        '[[robots]]\nid = "robot1"\nstart = "dock1"\n'
        '[[robots]]\nid = "robot2"\nstart = "dock4"\n'
        '[[tasks]]\nid = "t1"\nlocation = "south_w"\n'
        '[[tasks]]\nid = "t2"\nlocation = "theatre_2"\n'
        '[[humans]]\nid = "h1"\nroute = ["c_w4", "c_x3", "c_e4", "d_bay", "south_e"]\n'
    )
    record = dict(run_scenario(scenario).record)
    assert all_done(record), record["tasks"]


@pytest.mark.slow
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_hospital_delivery_finishes_every_task_under_every_strategy(strategy: str) -> None:
    record = dict(run_scenario(HOSPITAL / "delivery.toml", strategy=strategy).record)
    assert all_done(record), (strategy, record["tasks"])
