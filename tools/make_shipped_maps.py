"""Write the shipped Moving AI maps in Nav2 format:
formation_planner/maps/movingai-warehouse.{yaml,pgm} and movingai-room.{yaml,pgm}.

Both come from the Moving AI Lab files shipped in
formation_planner/maps/benchmarks/movingai/ (see ../SOURCES.md there), one
image pixel per Moving AI cell, origin (0, 0), no rotation. A Moving AI file
has no scale, so the script chooses one: a corridor ``n`` cells wide is
``n * resolution`` metres wide, and the scenario suite drives formations of
3 to 9 AGVs of radius 0.3 m (diameter 0.6 m) whose narrow passages should
be two to four AGV diameters wide (1.2 m .. 2.4 m).

Measured in the source files (the free run through each free cell along x
and along y, the smaller of the two, over all free cells; '.' free, 'T'/'@'
blocked; both files are one 4-connected free region with no diagonal
pinch, i.e. no two blocked cells touching only at a corner):

* warehouse-10-20-10-2-1.map (161 x 63): the aisles between the shelf rows
  and the cross-aisles between the 10 x 2 shelf blocks are **1 cell** wide;
  the open areas at the west and east ends are 25 cells wide, the long
  north and south aisles 1 cell (next to the 1-cell wall);
* room-32-32-4.map (32 x 32): the doors are **1 cell** wide, the rooms 3 x 3
  cells (7 cells where a wall is missing), walls 1 cell thick.

Resolution 2.0 m for both: the narrowest corridor becomes 1 cell x 2.0 m =
2.0 m = 3.3 AGV diameters (an AGV in it keeps 0.7 m to either side; a
formation goes through in single file), inside the wanted 1.8 .. 2.4 m;
shelf blocks become 20 m x 4 m racks and rooms 6 m x 6 m.

* movingai-warehouse: at 2.0 m the whole map would be 322 m x 126 m, so it
  is cropped to file rows 0..39 (top first) and columns 19..58: 40 x 40
  cells = 80 m x 80 m. The crop keeps the north wall and the north aisle, a
  7-cell (14 m) strip of the west open area as the staging apron, and three
  columns of complete shelf blocks (13 rows each) with their 1-cell aisles;
  its east edge runs along a cross-aisle and its south edge along a shelf
  row, so no shelf block is cut.
* movingai-room: the whole map, 32 x 32 cells = 64 m x 64 m.

Run from the repository root:  python tools/make_shipped_maps.py
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from formation_planner.maps import load_movingai_map, package_map, write_nav2_map  # noqa: E402

RESOLUTION = 2.0  # metres per Moving AI cell (see the docstring)

#: name -> (source under maps/, crop as (first file row, last file row, first column, last column)
#: inclusive, file rows counted from the top as in the .map file; None keeps the whole map)
MAPS = {
    "movingai-warehouse": ("benchmarks/movingai/warehouse-10-20-10-2-1.map", (0, 39, 19, 58)),
    "movingai-room": ("benchmarks/movingai/room-32-32-4.map", None),
}


def build(source: str, crop: tuple[int, int, int, int] | None) -> np.ndarray:
    """OccupancyGrid values (int8, row 0 = bottom) of a Moving AI map, cropped."""
    vals = load_movingai_map(package_map(source)).values
    if crop is not None:
        r0, r1, c0, c1 = crop
        vals = vals[::-1][r0:r1 + 1, c0:c1 + 1][::-1]  # crop in file rows, then back to row 0 = bottom
    return np.ascontiguousarray(vals)


def narrowest_corridor_cells(occupied: np.ndarray) -> int:
    """Smallest, over free cells, of the free run through the cell along x or y."""
    free = ~np.asarray(occupied, dtype=bool)

    def runs(f: np.ndarray) -> np.ndarray:
        out = np.zeros(f.shape, dtype=np.int64)
        for r, row in enumerate(f):
            edges = np.flatnonzero(np.diff(np.concatenate([[0], row.astype(np.int8), [0]])))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                out[r, a:b] = b - a
        return out

    return int(np.minimum(runs(free), runs(free.T).T)[free].min())


def main() -> None:
    out_dir = ROOT / "formation_planner" / "maps"
    for name, (source, crop) in MAPS.items():
        vals = build(source, crop)
        y = write_nav2_map(vals, out_dir / f"{name}.yaml", f"{name}.pgm", resolution=RESOLUTION, origin=(0.0, 0.0))
        h, w = vals.shape
        n = narrowest_corridor_cells(vals == 100)
        print(f"wrote {y} and {name}.pgm: {w} x {h} cells = {w * RESOLUTION:g} m x {h * RESOLUTION:g} m, "
              f"{int((vals == 100).sum())} occupied; narrowest corridor {n} cell(s) = {n * RESOLUTION:g} m")


if __name__ == "__main__":
    main()
