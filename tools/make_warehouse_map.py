"""Write the shipped warehouse maps: formation_planner/maps/warehouse.{yaml,pgm}
at 1 m per cell and warehouse-5cm.{yaml,png}, the same floor at 0.05 m per
cell (1000 x 1000), the resolution real AGV maps come at.

The AGV case of Liang et al. 2022: a 50 m x 50 m floor at 1 m resolution,
origin (0, 0), the formation starting in the top-left corner near (1.8, 48.5)
and driving to (49.5, 0.5) in the bottom-right corner.

Layout (x to the right, y up, metres; every shelf block is a rectangle
[x0, x1) x [y0, y1)):

* west and centre banks: five rows of horizontal racks 2 m deep at
  y = 8, 15, 22, 29, 36, each row split into a 12 m block (x 6..18) and a
  10 m block (x 23..33) by a 5 m cross-aisle; 5 m aisles between the rows;
* east bank: vertical racks 2 m wide and 11 m long in two tiers
  (y 10..21 and 26..37), one free-standing (x 40..42) and one against the
  east edge (x 47..50), with a 5 m aisle between them and a 5 m cross-aisle
  between the tiers;
* a north row of two racks (x 12..24 and 29..39, y 43..45) along a 5 m
  north aisle;
* open areas: the staging apron in the north-west (x 0..12, y 38..50) where
  the formation assembles, the 8 m loading-dock aisle along the south edge,
  and the dock apron in the south-east (x 33..50, y 0..10) around the goal.

There is no perimeter wall: the map edge is the boundary. Every gap between
two shelf blocks, and between a block and the map edge unless the block
touches it, is at least 5 m, so the map inflated by 2.0 m keeps a one-cell
lane in every aisle.

Run from the repository root:  python tools/make_warehouse_map.py
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from formation_planner.maps import write_nav2_map  # noqa: E402

SIZE_M = 50
#: Shipped map name -> (metres per cell, image file).
VERSIONS = {"warehouse": (1.0, "warehouse.pgm"), "warehouse-5cm": (0.05, "warehouse-5cm.png")}

#: Shelf blocks as (x0, x1, y0, y1) in metres.
SHELVES = (
    # west bank (12 m) and centre bank (10 m), five rows 2 m deep
    *((6, 18, y, y + 2) for y in (8, 15, 22, 29, 36)),
    *((23, 33, y, y + 2) for y in (8, 15, 22, 29, 36)),
    # east bank: vertical racks, two tiers
    (40, 42, 10, 21), (40, 42, 26, 37),
    (47, 50, 10, 21), (47, 50, 26, 37),
    # north row
    (12, 24, 43, 45), (29, 39, 43, 45),
)


def build(resolution: float) -> np.ndarray:
    """Occupancy (bool, row 0 = bottom) of the warehouse floor at ``resolution`` m per cell."""
    n = round(SIZE_M / resolution)
    occ = np.zeros((n, n), dtype=bool)
    for x0, x1, y0, y1 in SHELVES:
        occ[round(y0 / resolution):round(y1 / resolution), round(x0 / resolution):round(x1 / resolution)] = True
    return occ


def main() -> None:
    for name, (resolution, image) in VERSIONS.items():
        occ = build(resolution)
        out = ROOT / "formation_planner" / "maps" / f"{name}.yaml"
        write_nav2_map(occ, out, image, resolution=resolution, origin=(0.0, 0.0))
        print(f"wrote {out} and {image}: {occ.shape[1]} x {occ.shape[0]} cells, "  # noqa: T201
              f"{int(occ.sum())} occupied")


if __name__ == "__main__":
    main()
