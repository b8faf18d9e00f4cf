"""The Nav2 maps made from Moving AI files (tools/make_shipped_maps.py):
formation_planner/maps/movingai-warehouse.{yaml,pgm} and movingai-room.{yaml,pgm}."""

import importlib.util
import pathlib

import numpy as np
import pytest
from scipy import ndimage

from agv_common.clearance import clearance
from agv_common.grid import GridMap
from formation_planner.maps import load_map, load_movingai_map, package_map, resolve_map

ROOT = pathlib.Path(__file__).resolve().parents[1]
RES = 2.0
AGV_RADIUS = 0.3
#: name -> (width, height) in cells
SIZES = {"movingai-warehouse": (40, 40), "movingai-room": (32, 32)}


def _grid(name: str) -> GridMap:
    return load_map(name).grid()


def _lattice_clearance(g: GridMap) -> np.ndarray:
    """Clearance (map edge as a wall) on the half-cell lattice: cell centres,
    edge midpoints and corners, shape (2H+1, 2W+1), index [2*iy+1, 2*ix+1]
    the centre of cell (ix, iy). Points on the far edges lie off the map (0)."""
    x0, _, y0, _ = g.extent
    ys, xs = np.mgrid[0:2 * g.height + 1, 0:2 * g.width + 1]
    pts = np.column_stack([x0 + xs.ravel() * g.resolution / 2, y0 + ys.ravel() * g.resolution / 2])
    return clearance(g, pts).reshape(xs.shape)


@pytest.mark.parametrize("name", sorted(SIZES))
def test_loads_by_name_with_claimed_size_and_resolution(name):
    p = package_map(name)
    assert p.name == f"{name}.yaml" and p.with_suffix(".pgm").is_file()
    assert resolve_map(name) == p
    m = load_map(resolve_map(name))
    assert (m.width, m.height) == SIZES[name]
    assert m.resolution == RES and m.origin == (0.0, 0.0)
    assert set(np.unique(m.values).tolist()) == {0, 100}
    x0, x1, y0, y1 = m.grid().extent
    assert (x1 - x0, y1 - y0) == (SIZES[name][0] * RES, SIZES[name][1] * RES)
    assert max(x1 - x0, y1 - y0) <= 80.0


def test_room_is_the_moving_ai_file():
    src = load_movingai_map(package_map("benchmarks/movingai/room-32-32-4.map")).grid()
    np.testing.assert_array_equal(_grid("movingai-room").occupied, src.occupied)


def test_warehouse_is_the_documented_crop():
    src = load_movingai_map(package_map("benchmarks/movingai/warehouse-10-20-10-2-1.map")).values
    crop = src[::-1][0:40, 19:59][::-1]  # file rows 0..39 (top first), columns 19..58
    np.testing.assert_array_equal(_grid("movingai-warehouse").occupied, crop == 100)
    # north wall along the top, shelf row along the bottom, a cross-aisle down the east edge
    occ = _grid("movingai-warehouse").occupied
    assert occ[-1].all() and not occ[:-1, -1].any() and occ[0, 7:17].all()


def test_the_script_reproduces_the_shipped_files(tmp_path):
    spec = importlib.util.spec_from_file_location("make_shipped_maps", ROOT / "tools" / "make_shipped_maps.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.RESOLUTION == RES
    for name, (source, crop) in mod.MAPS.items():
        vals = mod.build(source, crop)
        np.testing.assert_array_equal(vals == 100, _grid(name).occupied)
        assert mod.narrowest_corridor_cells(vals == 100) == 1


@pytest.mark.parametrize("name", sorted(SIZES))
def test_free_space_is_one_component(name):
    free = ~_grid(name).occupied
    labels, n = ndimage.label(free)  # 4-connected
    assert n == 1, f"{n} components; largest holds {np.bincount(labels.ravel())[1:].max() / free.sum():.1%}"
    # no diagonal pinch: two occupied cells touching only at a corner
    o = ~free
    a, b, c, d = o[:-1, :-1], o[1:, 1:], o[:-1, 1:], o[1:, :-1]  # the four cells of each 2 x 2 block
    pinch = (a & b & ~c & ~d) | (c & d & ~a & ~b)
    assert not pinch.any()


@pytest.mark.parametrize("name", sorted(SIZES))
def test_a_disc_of_1_9_m_reaches_all_free_space(name):
    # every lattice point with clearance >= 0.95 m: one 4-connected set holding every free cell centre,
    # so the narrowest passage is at least 1.9 m wide (an AGV of radius 0.3 m keeps >= 0.65 m to spare)
    g = _grid(name)
    c = _lattice_clearance(g)
    labels, _ = ndimage.label(c >= 0.95)
    centres = labels[1::2, 1::2][~g.occupied]
    assert (centres > 0).all() and len(np.unique(centres)) == 1
    assert c[1::2, 1::2][~g.occupied].min() >= RES / 2 - 1e-12 > AGV_RADIUS


def test_warehouse_aisles_are_2_m():
    # among the shelves (x > 14 m) a disc of radius 1.05 m fits only at the isolated centres of the
    # aisle crossings (sqrt(2) m to the four shelf corners) and can move nowhere: every aisle there
    # is 2.0 m wide (with the 1.9 m test above); the staging apron (x < 14 m) is 14 m wide
    g = _grid("movingai-warehouse")
    c = _lattice_clearance(g)
    x = np.arange(c.shape[1]) * g.resolution / 2
    wide = (c >= 1.05) & (x > 14.0)[None, :]
    labels, n = ndimage.label(wide)
    # the 2 inner cross-aisles x the 12 aisles between shelf rows (the crossings on the north aisle and
    # on the east-edge cross-aisle have a wall or the map edge 1 m away)
    assert n == 2 * 12 and (np.bincount(labels.ravel())[1:] == 1).all()
    np.testing.assert_allclose(c[wide], np.sqrt(2.0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.max(), 7.0, rtol=0, atol=1e-12)  # the middle of the apron (x = 7 m)
    # the centre line of an aisle: clearance exactly 1.0 m, and 0.5 m half-way to a shelf
    y_aisle = (39 - 7 + 0.5) * RES  # file row 7: a 1-cell aisle between two shelf rows
    pts = np.column_stack([np.full(3, 30.0), [y_aisle, y_aisle + 0.5, y_aisle - 0.5]])
    np.testing.assert_allclose(clearance(g, pts), [1.0, 0.5, 0.5], rtol=0, atol=1e-12)


def test_room_doors_are_2_m():
    # a disc wider than 2.0 m (radius 1.05 m) passes no door: the rooms fall apart
    g = _grid("movingai-room")
    c = _lattice_clearance(g)
    _, n = ndimage.label(c >= 1.05)
    assert n == 77, n  # measured: every room (or merged room) is cut off, some into several pockets
    # a door: file row 4 is a wall with a gap at column 3 -> GridMap cell (3, 27); jambs 1 m either side
    assert not g.occupied[27, 3] and g.occupied[27, 2] and g.occupied[27, 4]
    np.testing.assert_allclose(clearance(g, [[7.0, 55.0]]), [1.0], rtol=0, atol=1e-12)
    # the middle of a 3 x 3-cell room is 3 m from its walls
    assert c.max() >= 3.0
