"""Moving AI benchmark files: ``.map`` grids and ``.scen`` scenario lists.

Moving AI files are written top row first, so both readers flip the rows to
the :class:`~agv_common.grid.GridMap` convention (row 0 the bottom). Every
malformed input raises :class:`~agv_common.errors.MapError` naming the file
and the line at fault.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass

import numpy as np

from agv_common.errors import MapError
from formation_planner.maps.loaded import _FREE, _OCCUPIED, LoadedMap, _read_text

__all__ = ["Scenario", "load_movingai_map", "load_scenarios", "MOVINGAI_FREE", "MOVINGAI_BLOCKED"]

#: Moving AI characters that a ground robot may enter.
MOVINGAI_FREE = ".GS"
#: Moving AI characters that block (out of bounds, trees, water).
MOVINGAI_BLOCKED = "@OTW"


@dataclass(frozen=True)
class Scenario:
    """One line of a Moving AI ``.scen`` file.

    ``start_cell`` / ``goal_cell`` are GridMap cells ``(ix, iy)`` (row 0 at
    the bottom, i.e. after the row flip); ``start_xy`` / ``goal_xy`` their
    world centres at resolution 1 m and origin (0, 0).
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start_cell: tuple[int, int]
    goal_cell: tuple[int, int]
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    optimal_length: float


def _read_lines(path: pathlib.Path) -> list[str]:
    text = _read_text(path)
    return [ln.rstrip("\r\n").rstrip("\r") for ln in text.split("\n")]


def _header_int(lines: list[str], i: int, key: str, where: str) -> int:
    if i >= len(lines):
        raise MapError(f"{where}: line {i + 1}: expected '{key} N', file ends")
    parts = lines[i].split()
    if len(parts) != 2 or parts[0] != key:
        raise MapError(f"{where}: line {i + 1}: expected '{key} N', got {lines[i]!r}")
    try:
        n = int(parts[1])
    except ValueError:
        raise MapError(f"{where}: line {i + 1}: {key} must be a whole number, got {parts[1]!r}") from None
    if n <= 0:
        raise MapError(f"{where}: line {i + 1}: {key} must be > 0, got {n}")
    return n


def load_movingai_map(path) -> LoadedMap:
    """Load a Moving AI ``.map`` file (``type octile`` grid).

    ``.`` ``G`` ``S`` are free (0), ``@`` ``O`` ``T`` ``W`` occupied (100).
    The file's row 0 is the top; the result is flipped so that GridMap cell
    ``(ix, iy)`` is file column ``ix``, file row ``height - 1 - iy``.
    Resolution 1 m, origin (0, 0).

    Raises
    ------
    MapError
        For a missing file, a wrong header (line 1 ``type ...``, 2 ``height
        H``, 3 ``width W``, 4 ``map``), a wrong number of rows, a row of the
        wrong width or an unknown character; the message names the line.
    """
    p = pathlib.Path(path)
    where = str(p)
    lines = _read_lines(p)
    if not lines or not lines[0].split() or lines[0].split()[0] != "type" or len(lines[0].split()) != 2:
        got = lines[0] if lines else ""
        raise MapError(f"{where}: line 1: expected 'type octile', got {got!r}")
    height = _header_int(lines, 1, "height", where)
    width = _header_int(lines, 2, "width", where)
    if len(lines) < 4 or lines[3].strip() != "map":
        got = lines[3] if len(lines) > 3 else "end of file"
        raise MapError(f"{where}: line 4: expected 'map', got {got!r}")
    body = lines[4:]
    while body and body[-1].strip() == "":
        body.pop()
    if len(body) != height:
        raise MapError(f"{where}: header says height {height} but the file has {len(body)} map rows "
                       f"(lines 5..{4 + len(body)})")
    lut = np.full(256, -2, dtype=np.int16)
    for c in MOVINGAI_FREE:
        lut[ord(c)] = _FREE
    for c in MOVINGAI_BLOCKED:
        lut[ord(c)] = _OCCUPIED
    vals = np.empty((height, width), dtype=np.int8)
    for r, row in enumerate(body):
        lineno = 5 + r
        if len(row) != width:
            raise MapError(f"{where}: line {lineno}: row has {len(row)} characters, header says width {width}")
        try:
            codes = np.frombuffer(row.encode("ascii"), dtype=np.uint8)
        except UnicodeEncodeError:
            bad = next(c for c in row if ord(c) > 127)
            raise MapError(f"{where}: line {lineno}: unknown map character {bad!r}") from None
        v = lut[codes]
        if (v == -2).any():
            col = int(np.argmax(v == -2))
            raise MapError(
                f"{where}: line {lineno}, column {col + 1}: unknown map character {row[col]!r} "
                f"(free: {MOVINGAI_FREE!r}, blocked: {MOVINGAI_BLOCKED!r})"
            )
        vals[r] = v
    return LoadedMap(vals[::-1], 1.0, (0.0, 0.0), where)


def load_scenarios(path) -> list[Scenario]:
    """Parse a Moving AI ``.scen`` file.

    Lines after ``version 1`` are tab-separated ``bucket map width height sx
    sy gx gy optimal_length`` with (sx, sy) = (column, row), row 0 the top.

    Raises
    ------
    MapError
        For a missing file, a missing version line, a line with the wrong
        number of fields, non-numeric fields, or a start/goal off its map.
    """
    p = pathlib.Path(path)
    where = str(p)
    lines = _read_lines(p)
    if not lines or lines[0].split()[:1] != ["version"]:
        got = lines[0] if lines else ""
        raise MapError(f"{where}: line 1: expected 'version 1', got {got!r}")
    out: list[Scenario] = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) != 9:
            parts = line.split()
        if len(parts) != 9:
            raise MapError(f"{where}: line {i}: expected 9 fields "
                           f"(bucket map width height sx sy gx gy optimal_length), got {len(parts)}")
        try:
            bucket, w, h, sx, sy, gx, gy = (int(parts[k]) for k in (0, 2, 3, 4, 5, 6, 7))
            opt = float(parts[8])
        except ValueError:
            raise MapError(f"{where}: line {i}: non-numeric field in {line!r}") from None
        if w <= 0 or h <= 0 or not (0 <= sx < w and 0 <= gx < w and 0 <= sy < h and 0 <= gy < h):
            raise MapError(f"{where}: line {i}: start or goal lies outside the {w} x {h} map")
        if not math.isfinite(opt) or opt < 0:
            raise MapError(f"{where}: line {i}: optimal_length must be finite and >= 0, got {opt!r}")
        s_cell = (sx, h - 1 - sy)
        g_cell = (gx, h - 1 - gy)
        out.append(Scenario(
            bucket=bucket, map_name=parts[1].strip(), width=w, height=h,
            start_cell=s_cell, goal_cell=g_cell,
            start_xy=(s_cell[0] + 0.5, s_cell[1] + 0.5),
            goal_xy=(g_cell[0] + 0.5, g_cell[1] + 0.5),
            optimal_length=opt,
        ))
    return out
