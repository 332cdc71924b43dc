"""Occupancy grids, Fast Marching distance fields, paths by descent, and the field cache."""

from __future__ import annotations

import functools
import io
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, Polygon, box

from desmrta.maps.fields import (
    DistanceField,
    FieldCache,
    Trails,
    compute_field,
    descend,
    resample,
)
from desmrta.maps.grid import OccupancyGrid, rasterise
from desmrta.spec.world import World

RES_M = 0.05
ROBOT_RADIUS_M = 0.325
INFLATION_M = 0.375  # robot radius plus the default clearance margin
DESCENT_STEP_M = 0.05
SPACING_M = 0.25

L_CORNER = np.array([6.0, 2.0])
L_GOAL = (7.0, 7.0)


def _world(name: str, free: Polygon | MultiPolygon) -> World:
    return World(name, Path("."), free, free.boundary)


def _grid(world: World) -> OccupancyGrid:
    return rasterise(world, RES_M, INFLATION_M)


# an L-shaped corridor, 2 m wide, turning left round the reflex corner (6, 2)
L_WORLD = _world("ell", Polygon([(0, 0), (8, 0), (8, 8), (6, 8), (6, 2), (0, 2)]))
# a U (two arms joined at the bottom) and a C (an arm folding back): paths that hug a wall
# along a tangent, where descent used to drift out of the navigable cells
U_WORLD = _world("u", Polygon([(0, 0), (6, 0), (6, 5), (4, 5), (4, 1.5), (2, 1.5), (2, 5), (0, 5)]))
C_WORLD = _world(
    "c", Polygon([(0, 0), (5, 0), (5, 1.2), (1.2, 1.2), (1.2, 2.8), (5, 2.8), (5, 4), (0, 4)])
)
PILLAR_WORLD = _world(
    "pillar",
    box(0, 0, 10, 6).difference(box(4, 2, 5, 4)).difference(shapely.Point(7.3, 1.7).buffer(0.6)),
)

WORLDS = {"l": L_WORLD, "u": U_WORLD, "c": C_WORLD, "pillar": PILLAR_WORLD}


@functools.cache
def _cached_grid(name: str) -> OccupancyGrid:
    return _grid(WORLDS[name])


@pytest.fixture(scope="module")
def room_grid(tiny_world: World) -> OccupancyGrid:
    return _grid(tiny_world)


@pytest.fixture(scope="module")
def room_field(room_grid: OccupancyGrid) -> DistanceField:
    return compute_field(room_grid, (8.0, 3.0))


@pytest.fixture(scope="module")
def l_field() -> DistanceField:
    return compute_field(_cached_grid("l"), L_GOAL)


def _geodesic_round_corner(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Shortest path from ``a`` to ``b`` wrapping the L's reflex corner, buffered by ρ.

    In the configuration space the corner is a disc of radius ρ (the inflation): the path is
    the tangent from ``a`` to the disc, the arc round it, and the tangent on to ``b``.
    """
    rho = INFLATION_M
    va, vb = np.asarray(a) - L_CORNER, np.asarray(b) - L_CORNER
    da, db = float(np.hypot(*va)), float(np.hypot(*vb))
    # the walls fill the corner's upper-left quadrant, so the path turns counter-clockwise
    # (seen from the corner) from a's direction to b's, through the free three quadrants
    turn = (math.atan2(vb[1], vb[0]) - math.atan2(va[1], va[0])) % (2 * math.pi)
    arc = turn - math.acos(rho / da) - math.acos(rho / db)
    assert arc > 0, "the straight line must be blocked for this formula"
    return math.sqrt(da * da - rho * rho) + math.sqrt(db * db - rho * rho) + rho * arc


def _arc_point(polyline: np.ndarray, s: float) -> np.ndarray:
    """The point at arc length ``s`` along ``polyline``, walking it segment by segment."""
    for p, q in itertools.pairwise(polyline):
        seg = float(np.hypot(*(q - p)))
        if s <= seg:
            return p + (q - p) * (s / seg if seg > 0 else 0.0)
        s -= seg
    return polyline[-1]


def _min_wall_distance(world: World, waypoints: np.ndarray) -> tuple[float, float]:
    """Smallest distance to a wall of the waypoints, and of the segments between them."""
    walls = world.free.boundary
    points = shapely.points(waypoints)
    segments = shapely.linestrings(np.stack([waypoints[:-1], waypoints[1:]], axis=1))
    return float(shapely.distance(walls, points).min()), float(
        shapely.distance(walls, segments).min()
    )


# -- the grid ----------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-3.0, 13.0, allow_nan=False),
    y=st.floats(-3.0, 9.0, allow_nan=False),
)
def test_one_point_s_cell_is_the_vectorised_cell_of(x: float, y: float) -> None:
    grid = _cached_grid("pillar")  # 10 × 6 m: the draws reach 3 m beyond every side
    row, col = grid.cell_of(np.array([[x, y]]))
    assert grid.cell_of_point(x, y) == (int(row[0]), int(col[0]))


def test_grid_marks_cells_by_clearance(room_grid: OccupancyGrid, tiny_world: World) -> None:
    assert room_grid.is_navigable((5.0, 3.0))
    assert room_grid.is_navigable((0.5, 0.5))  # 0.5 m from both walls
    assert not room_grid.is_navigable((0.3, 3.0))  # inside the robot's radius of a wall
    assert not room_grid.is_navigable((-1.0, 3.0))  # off the map
    # every navigable cell centre keeps the inflation from the true walls, to within the
    # rasterisation (half a cell diagonal)
    rows, cols = np.nonzero(room_grid.navigable)
    centres = np.column_stack(
        (
            room_grid.origin[0] + (cols + 0.5) * RES_M,
            room_grid.origin[1] + (rows + 0.5) * RES_M,
        )
    )
    clearance = shapely.distance(tiny_world.free.boundary, shapely.points(centres))
    assert clearance.min() >= INFLATION_M - RES_M / math.sqrt(2)
    # and the navigable band reaches the inflation, not less: in a 10 × 6 room inflated by
    # 0.375 m the navigable cell centres span 9.25 m × 5.25 m
    width = (cols.max() - cols.min()) * RES_M
    height = (rows.max() - rows.min()) * RES_M
    assert width == pytest.approx(10 - 2 * INFLATION_M, abs=RES_M)
    assert height == pytest.approx(6 - 2 * INFLATION_M, abs=RES_M)


# -- distances ---------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(x=st.floats(0.4, 9.6), y=st.floats(0.4, 5.6))
def test_open_room_distance_is_euclidean(room_field: DistanceField, x: float, y: float) -> None:
    assume(room_field.grid.is_navigable((x, y)))
    euclid = math.hypot(x - 8.0, y - 3.0)
    assume(euclid > 1.0)  # the relative error of a near-goal point is rasterisation noise
    assert room_field.at((x, y)) == pytest.approx(euclid, rel=0.02)


def test_open_room_distance_vectorised(room_field: DistanceField) -> None:
    pts = np.array([[1.0, 1.0], [2.0, 5.0], [5.0, 3.0], [9.5, 0.5]])
    expected = np.hypot(pts[:, 0] - 8.0, pts[:, 1] - 3.0)
    np.testing.assert_allclose(room_field.at_many(pts), expected, rtol=0.02)
    assert room_field.at((8.0, 3.0)) == pytest.approx(0.0, abs=RES_M)


@pytest.mark.parametrize(
    "start", [(1.0, 1.0), (0.5, 0.5), (3.0, 1.5), (4.0, 0.5), (5.0, 1.2), (1.0, 1.6)]
)
def test_l_corridor_distance_wraps_the_buffered_corner(
    l_field: DistanceField, start: tuple[float, float]
) -> None:
    expected = _geodesic_round_corner(start, L_GOAL)
    # the straight line is far shorter: the check really measures the detour
    assert expected > math.dist(start, L_GOAL) + 0.3
    assert l_field.at(start) == pytest.approx(expected, rel=0.02)


def test_l_corridor_straight_where_in_sight(l_field: DistanceField) -> None:
    # from the elbow square the goal is in sight, more than ρ from the corner
    assert l_field.at((7.0, 1.0)) == pytest.approx(6.0, rel=0.02)
    assert l_field.at((7.5, 0.5)) == pytest.approx(math.hypot(0.5, 6.5), rel=0.02)


def test_adaptive_steps_keep_the_path_length(l_field: DistanceField) -> None:
    start = (1.0, 1.0)
    fine = resample(descend(l_field, start, DESCENT_STEP_M), SPACING_M)
    coarse_poly = descend(l_field, start, DESCENT_STEP_M, max_step_m=SPACING_M)
    coarse = resample(coarse_poly, SPACING_M)
    length = lambda p: float(np.hypot(*np.diff(p, axis=0).T).sum())  # noqa: E731
    assert abs(length(coarse) - length(fine)) / length(fine) < 0.01
    assert len(coarse_poly) < len(descend(l_field, start, DESCENT_STEP_M)) / 2


def test_descended_path_length_matches_the_field(l_field: DistanceField) -> None:
    start = (1.0, 1.0)
    path = descend(l_field, start, DESCENT_STEP_M)
    np.testing.assert_allclose(path[0], start)
    np.testing.assert_allclose(path[-1], L_GOAL)
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    assert length == pytest.approx(_geodesic_round_corner(start, L_GOAL), rel=0.02)


def test_unreachable_goal_is_inf_and_descent_refuses() -> None:
    world = _world("apart", MultiPolygon([box(0, 0, 3, 3), box(4, 0, 7, 3)]))
    field = compute_field(_grid(world), (1.5, 1.5))
    assert field.at((5.5, 1.5)) == math.inf
    assert np.all(np.isinf(field.at_many(np.array([[5.0, 1.0], [6.0, 2.0]]))))
    assert field.at((2.0, 2.0)) == pytest.approx(math.hypot(0.5, 0.5), rel=0.05)
    with pytest.raises(ValueError, match="not connected"):
        descend(field, (5.5, 1.5))


@pytest.mark.parametrize(("width_m", "reachable"), [(0.6, False), (1.0, True)])
def test_a_corridor_narrower_than_the_robot_disconnects(width_m: float, reachable: bool) -> None:
    half = width_m / 2
    free = shapely.union_all([box(0, 0, 3, 3), box(3, 1.5 - half, 5, 1.5 + half), box(5, 0, 8, 3)])
    field = compute_field(_grid(_world("door", free)), (1.5, 1.5))
    d = field.at((6.5, 1.5))
    if reachable:
        assert d == pytest.approx(5.0, rel=0.02)
    else:
        assert d == math.inf


# -- paths -------------------------------------------------------------------------------


def _navigable_point(data: st.DataObject, grid: OccupancyGrid) -> tuple[float, float]:
    """A point anywhere in a navigable cell."""
    rows, cols = np.nonzero(grid.navigable)
    k = data.draw(st.integers(0, len(rows) - 1))
    du, dv = data.draw(st.tuples(st.floats(0.02, 0.98), st.floats(0.02, 0.98)))
    return (
        grid.origin[0] + (cols[k] + du) * grid.resolution_m,
        grid.origin[1] + (rows[k] + dv) * grid.resolution_m,
    )


@settings(max_examples=80, deadline=None)
@given(name=st.sampled_from(sorted(WORLDS)), data=st.data(), adaptive=st.booleans())
def test_paths_keep_the_robot_radius_from_every_wall(
    name: str, data: st.DataObject, adaptive: bool
) -> None:
    world, grid = WORLDS[name], _cached_grid(name)
    start = _navigable_point(data, grid)
    goal = _navigable_point(data, grid)
    assume(math.dist(start, goal) > SPACING_M)
    # adaptive: the navigation model's long steps far from walls (max = waypoint spacing)
    max_step = SPACING_M if adaptive else None
    polyline = descend(compute_field(grid, goal), start, DESCENT_STEP_M, max_step_m=max_step)
    # every step of the descent stays in navigable cells
    assert all(grid.is_navigable((float(x), float(y))) for x, y in polyline)
    waypoints = resample(polyline, SPACING_M)
    near_point, near_segment = _min_wall_distance(world, waypoints)
    assert near_point >= ROBOT_RADIUS_M
    assert near_segment >= ROBOT_RADIUS_M


@pytest.mark.parametrize(
    ("world", "start", "goal"),
    [
        # descent used to drift a cell out of the navigable band along the C's inner wall,
        # and the resampled chords then cut to 0.323 m of it
        (
            C_WORLD,
            (0.6475613290479493, 1.063369417427475),
            (1.7701313493830706, 3.4917818763155997),
        ),
        (U_WORLD, (1.12694845539281, 1.9624588800629121), (4.746803689036831, 3.7963425026979)),
    ],
)
def test_paths_along_a_tangent_wall_keep_their_margin(
    world: World, start: tuple[float, float], goal: tuple[float, float]
) -> None:
    grid = _grid(world)
    waypoints = resample(descend(compute_field(grid, goal), start, DESCENT_STEP_M), SPACING_M)
    near_point, near_segment = _min_wall_distance(world, waypoints)
    assert near_point >= ROBOT_RADIUS_M + 0.015
    assert near_segment >= ROBOT_RADIUS_M + 0.015


def test_l_corridor_path_keeps_the_radius(l_field: DistanceField) -> None:
    waypoints = resample(descend(l_field, (0.5, 0.5), DESCENT_STEP_M), SPACING_M)
    near_point, near_segment = _min_wall_distance(L_WORLD, waypoints)
    assert min(near_point, near_segment) >= ROBOT_RADIUS_M
    # the path does go round the corner: it passes within a few cm of the inflation
    corner = shapely.Point(*L_CORNER)
    assert shapely.LineString(waypoints).distance(corner) < INFLATION_M + 0.05


# -- resampling --------------------------------------------------------------------------


def test_resample_straight_line_every_spacing() -> None:
    out = resample(np.array([[0.0, 0.0], [1.1, 0.0]]), 0.25)
    np.testing.assert_allclose(out[:, 0], [0.0, 0.25, 0.5, 0.75, 1.0, 1.1])
    np.testing.assert_allclose(out[:, 1], 0.0)
    exact = resample(np.array([[0.0, 0.0], [0.0, 1.0]]), 0.25)
    np.testing.assert_allclose(exact[:, 1], [0.0, 0.25, 0.5, 0.75, 1.0])


def test_resample_bends_with_the_polyline() -> None:
    out = resample(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.3)
    expected = np.array(
        [[0, 0], [0.3, 0], [0.6, 0], [0.9, 0], [1, 0.2], [1, 0.5], [1, 0.8], [1, 1]], dtype=float
    )
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_resample_degenerate_polyline_keeps_both_ends() -> None:
    out = resample(np.array([[2.0, 3.0], [2.0, 3.0]]), 0.25)
    np.testing.assert_array_equal(out, [[2.0, 3.0], [2.0, 3.0]])


@settings(max_examples=60, deadline=None)
@given(
    points=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=2, max_size=8).map(
        np.array
    ),
    spacing=st.floats(0.05, 2.0),
)
def test_resample_points_lie_at_multiples_of_the_spacing(
    points: np.ndarray, spacing: float
) -> None:
    seg = np.hypot(*np.diff(points, axis=0).T)
    assume(np.all(seg > 1e-3))
    length = float(seg.sum())
    out = resample(points, spacing)
    assert len(out) == math.ceil(length / spacing - 1e-9) + 1
    np.testing.assert_allclose(out[0], points[0])
    np.testing.assert_allclose(out[-1], points[-1], atol=1e-9)
    for i, p in enumerate(out[:-1]):
        np.testing.assert_allclose(p, _arc_point(points, i * spacing), atol=1e-9)
    # chords never exceed the spacing (equal on straight stretches)
    assert np.all(np.hypot(*np.diff(out, axis=0).T) <= spacing + 1e-9)


def test_resampled_fmm_path_spacing(l_field: DistanceField) -> None:
    polyline = descend(l_field, (1.0, 1.0), DESCENT_STEP_M)
    out = resample(polyline, SPACING_M)
    chords = np.hypot(*np.diff(out, axis=0).T)
    assert np.all(chords <= SPACING_M + 1e-9)
    # arc length between waypoints is the spacing, so the chords fall short only at bends
    assert np.median(chords) == pytest.approx(SPACING_M, abs=1e-6)
    length = float(np.hypot(*np.diff(polyline, axis=0).T).sum())
    assert len(out) == math.ceil(length / SPACING_M - 1e-9) + 1


# -- the cache ---------------------------------------------------------------------------


def test_cache_memory_hit_returns_the_same_field(room_grid: OccupancyGrid) -> None:
    cache = FieldCache(directory=None)
    first = cache.get(room_grid, (8.0, 3.0))
    again = cache.get(room_grid, (8.0, 3.0))
    assert again is first
    assert (cache.hits, cache.disk_hits, cache.misses) == (1, 0, 1)
    other = cache.get(room_grid, (2.0, 3.0))
    assert other is not first
    assert cache.misses == 2
    assert other.at((2.0, 3.0)) == pytest.approx(0.0, abs=RES_M)


def test_cache_evicts_the_least_recently_used(room_grid: OccupancyGrid) -> None:
    cache = FieldCache(max_items=1, directory=None)
    a = cache.get(room_grid, (8.0, 3.0))
    cache.get(room_grid, (2.0, 3.0))
    assert cache.get(room_grid, (8.0, 3.0)) is not a
    assert (cache.hits, cache.misses) == (0, 3)


def test_cache_disk_round_trip(room_grid: OccupancyGrid, tmp_path: Path) -> None:
    writer = FieldCache(directory=tmp_path)
    fresh = writer.get(room_grid, (8.0, 3.0))
    files = list((tmp_path / "fields").glob("*.npy"))
    assert len(files) == 1
    assert not list((tmp_path / "fields").glob("*.tmp"))  # written atomically, no leftovers

    reader = FieldCache(directory=tmp_path)
    loaded = reader.get(room_grid, (8.0, 3.0))
    assert (reader.hits, reader.disk_hits, reader.misses) == (0, 1, 0)
    np.testing.assert_array_equal(loaded.values, fresh.values)
    np.testing.assert_array_equal(loaded.grad_x, fresh.grad_x)
    np.testing.assert_array_equal(loaded.grad_y, fresh.grad_y)
    assert loaded.goal == (8.0, 3.0)
    assert reader.get(room_grid, (8.0, 3.0)) is loaded  # and then from memory


def test_cache_without_a_directory_writes_nothing(
    room_grid: OccupancyGrid, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the folder is the session's choice: the cache itself never reads the environment
    monkeypatch.setenv("DESMRTA_CACHE_DIR", str(tmp_path))
    cache = FieldCache()
    assert cache.directory is None
    cache.get(room_grid, (8.0, 3.0))
    assert not any(tmp_path.iterdir())


def test_the_cache_folder_is_read_from_the_environment_at_the_boundary(tmp_path: Path) -> None:
    from desmrta.scenario.caches import Caches, cache_dir_from_env

    assert cache_dir_from_env({"DESMRTA_CACHE_DIR": ""}) is None
    assert cache_dir_from_env({"DESMRTA_CACHE_DIR": str(tmp_path)}) == tmp_path
    assert cache_dir_from_env({}) == Path.home() / ".cache" / "desmrta"
    assert Caches(tmp_path).fields.directory == tmp_path / "fields"
    assert Caches(None).fields.directory is None


def _save(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


def _npz() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, values=np.zeros(3))
    return buf.getvalue()


@pytest.mark.parametrize(
    "corrupt",
    [
        pytest.param(lambda good: b"not a numpy file", id="garbage"),
        pytest.param(lambda good: good[: len(good) // 2], id="truncated"),
        pytest.param(lambda good: good[:40], id="torn-header"),
        pytest.param(lambda good: b"", id="empty"),
        pytest.param(lambda good: _save(np.zeros((3, 4))), id="wrong-shape"),
        pytest.param(
            lambda good: _save(np.zeros(np.load(io.BytesIO(good)).shape, dtype=np.int64)),
            id="wrong-dtype",
        ),
        pytest.param(lambda good: _npz(), id="npz-archive"),
        pytest.param(lambda good: b"PK\x03\x04 not really a zip", id="bad-zip"),
    ],
)
def test_cache_recomputes_a_corrupt_file(
    room_grid: OccupancyGrid, tmp_path: Path, corrupt: object
) -> None:
    fresh = FieldCache(directory=tmp_path).get(room_grid, (8.0, 3.0))
    (path,) = (tmp_path / "fields").glob("*.npy")
    assert callable(corrupt)
    path.write_bytes(corrupt(path.read_bytes()))

    cache = FieldCache(directory=tmp_path)
    field = cache.get(room_grid, (8.0, 3.0))
    assert (cache.disk_hits, cache.misses) == (0, 1)
    np.testing.assert_array_equal(field.values, fresh.values)
    # and the bad file was overwritten with a good one
    np.testing.assert_array_equal(np.load(path, allow_pickle=False), fresh.values)


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(sorted(WORLDS)), data=st.data())
def test_joined_trails_keep_the_radius_and_reach_the_goal(name: str, data: st.DataObject) -> None:
    """Descents that join earlier ones (the navigation model's trails) are still sound."""
    world, grid = WORLDS[name], _cached_grid(name)
    goal = _navigable_point(data, grid)
    field = compute_field(grid, goal)
    trails = Trails(grid)
    for _ in range(6):
        start = _navigable_point(data, grid)
        assume(math.dist(start, goal) > SPACING_M)
        poly = descend(field, start, DESCENT_STEP_M, max_step_m=SPACING_M, trails=trails)
        assert tuple(poly[-1]) == pytest.approx(goal)
        waypoints = resample(poly, SPACING_M)
        near_point, near_segment = _min_wall_distance(world, waypoints)
        assert near_point >= ROBOT_RADIUS_M
        assert near_segment >= ROBOT_RADIUS_M
        length = float(np.hypot(*np.diff(waypoints, axis=0).T).sum())
        fresh = resample(descend(field, start, DESCENT_STEP_M, max_step_m=SPACING_M), SPACING_M)
        # joining happens within a cell of the earlier trail and continues from its next
        # point: at most about one waypoint spacing longer than a fresh descent
        assert length <= float(np.hypot(*np.diff(fresh, axis=0).T).sum()) + SPACING_M
    assert len(trails.paths) >= 1


def _reference_cells(grid: OccupancyGrid, polylines: list[np.ndarray]) -> dict:
    """The trail index written the plain way: every cell a segment's samples fall in, the
    first visitor (earliest trail, earliest segment) winning."""
    res = grid.resolution_m
    cells: dict[tuple[int, int], tuple[int, int]] = {}
    for tid, poly in enumerate(polylines):
        for i in range(len(poly) - 1):
            a, b = poly[i], poly[i + 1]
            # np.hypot, not math.hypot: the two differ in the last bit, and a segment one
            # cell long then gets one sample here and two in the index (or the reverse)
            n = max(1, int(float(np.hypot(*(b - a))) / res) + 1)
            for k in range(n):
                p = a + (k / n) * (b - a)
                rc = (int((p[1] - grid.origin[1]) / res), int((p[0] - grid.origin[0]) / res))
                cells.setdefault(rc, (tid, i))
    return cells


@settings(max_examples=10, deadline=None)
@given(name=st.sampled_from(sorted(WORLDS)), data=st.data())
def test_the_trail_index_is_the_first_visitor_of_every_crossed_cell(
    name: str, data: st.DataObject
) -> None:
    grid = _cached_grid(name)
    goal = _navigable_point(data, grid)
    field = compute_field(grid, goal)
    trails = Trails(grid)
    polylines = []
    for _ in range(4):
        start = _navigable_point(data, grid)
        assume(math.dist(start, goal) > SPACING_M)
        poly = descend(field, start, DESCENT_STEP_M, max_step_m=SPACING_M)
        trails.add(poly)
        polylines.append(poly)
    expected = _reference_cells(grid, polylines)
    rows, cols = grid.shape
    for r in range(rows):
        for c in range(cols):
            assert trails.lookup(r, c) == expected.get((r, c)), (r, c)
    assert trails.lookup(-1, 0) is None and trails.lookup(rows, cols) is None


def test_a_sampled_field_pickles_and_samples_alike(room_field: DistanceField) -> None:
    """The cached sampler (a closure) is not part of a field's state: a field pickles after
    its first sample, and the copy samples as the original does."""
    import pickle

    before = room_field.at((1.3, 1.7))
    copy = pickle.loads(pickle.dumps(room_field))
    assert "sampler" not in copy.__dict__
    assert copy.at((1.3, 1.7)) == before
    assert copy.sampler(2.1, 0.9) == room_field.sampler(2.1, 0.9)
