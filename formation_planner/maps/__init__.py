"""Map files: Nav2 ``map_server`` YAML + image, Moving AI ``.map`` and ``.scen``.

The readers and writer live in one module per format
(:mod:`formation_planner.maps.nav2`, :mod:`formation_planner.maps.movingai`;
:class:`LoadedMap` in :mod:`formation_planner.maps.loaded`); this package
re-exports them and adds the dispatch by file name (:func:`load_map`,
:func:`resolve_map`) and the maps shipped in this folder
(:func:`package_map`).

Every loader returns a :class:`LoadedMap` whose ``values`` follow the
``nav_msgs/OccupancyGrid`` convention (0 free, 100 occupied, -1 unknown, and
1..99 in Nav2's *scale* / *raw* modes) with row 0 the **bottom** row, the
:class:`~agv_common.grid.GridMap` convention. Image files and Moving
AI files are written top row first, so both loaders flip the rows.

Every malformed input raises :class:`~agv_common.errors.MapError`
with a message naming the file and the key or line at fault; no other
exception type escapes a loader.
"""

from __future__ import annotations

import pathlib
from importlib import resources

from agv_common.errors import MapError
from formation_planner.maps.loaded import _FREE as _FREE
from formation_planner.maps.loaded import _OCCUPIED as _OCCUPIED
from formation_planner.maps.loaded import _UNKNOWN as _UNKNOWN
from formation_planner.maps.loaded import LoadedMap
from formation_planner.maps.loaded import _read_text as _read_text
from formation_planner.maps.movingai import (
    MOVINGAI_BLOCKED,
    MOVINGAI_FREE,
    Scenario,
    load_movingai_map,
    load_scenarios,
)
from formation_planner.maps.movingai import _header_int as _header_int
from formation_planner.maps.movingai import _read_lines as _read_lines
from formation_planner.maps.nav2 import _NAV2_MODES as _NAV2_MODES
from formation_planner.maps.nav2 import _image_shade as _image_shade
from formation_planner.maps.nav2 import _number as _number
from formation_planner.maps.nav2 import _read_yaml as _read_yaml
from formation_planner.maps.nav2 import load_nav2_map, write_nav2_map

# (The ``_x as _x`` imports keep the private helpers of the former single
# module formation_planner/maps.py importable from here.)
__all__ = [
    "LoadedMap",
    "Scenario",
    "load_map",
    "resolve_map",
    "load_nav2_map",
    "load_movingai_map",
    "load_scenarios",
    "package_map",
    "write_nav2_map",
    "MOVINGAI_FREE",
    "MOVINGAI_BLOCKED",
]


def resolve_map(value, base_dir: pathlib.Path | None = None) -> pathlib.Path:
    """The map file meant by a map argument, parameter or fleet-file value.

    An existing file path (absolute, or relative to ``base_dir`` when given,
    else to the working directory) wins; otherwise the value names a shipped
    map (``"warehouse"``, see :func:`package_map`).

    Raises
    ------
    MapError
        When it is neither.
    """
    s = str(value)
    p = pathlib.Path(s).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = pathlib.Path(base_dir) / p
    if p.is_file():
        return p.resolve()
    if pathlib.Path(s).is_absolute() or s.startswith("."):
        raise MapError(f"map file {str(p)!r} does not exist")
    try:
        return package_map(s)
    except MapError as exc:
        raise MapError(f"{s!r} is neither a map file (looked for {str(p)!r}) nor a shipped map: {exc}") from None


def load_map(path) -> LoadedMap:
    """Load a map by extension: ``.yaml``/``.yml`` (Nav2) or ``.map`` (Moving AI).

    ``path`` may also name a shipped map (``"warehouse"``): see :func:`resolve_map`.

    Raises
    ------
    MapError
        For a missing file, any other extension or a malformed file.
    """
    p = resolve_map(path)
    ext = p.suffix.lower()
    if ext in (".yaml", ".yml"):
        return load_nav2_map(p)
    if ext == ".map":
        return load_movingai_map(p)
    raise MapError(f"{str(p)!r}: unknown map format {ext or '(no extension)'!r}; "
                   "expected .yaml/.yml (Nav2 map_server) or .map (Moving AI)")


def _maps_root() -> pathlib.Path:
    return pathlib.Path(str(resources.files("formation_planner") / "maps"))


def package_map(name: str) -> pathlib.Path:
    """Path of a map shipped with the package.

    Parameters
    ----------
    name : str
        ``"warehouse"`` (-> ``maps/warehouse.yaml``), or a path relative to
        ``maps/`` such as ``"benchmarks/movingai/maze-32-32-2.map"``. A name
        without extension tries ``.yaml`` then ``.map``.

    Raises
    ------
    MapError
        When no such file is shipped; the message lists the shipped maps.
    """
    root = _maps_root()
    rel = pathlib.PurePosixPath(str(name).replace("\\", "/"))
    if rel.is_absolute() or ".." in rel.parts or not str(name).strip():
        raise MapError(f"package map name must be a relative path inside maps/, got {name!r}")
    candidates = [root / rel]
    if not rel.suffix:
        candidates += [root / f"{rel}.yaml", root / f"{rel}.map"]
    for c in candidates:
        if c.is_file():
            return c
    shipped = sorted(
        str(f.relative_to(root)).replace("\\", "/")
        for f in root.rglob("*")
        if f.is_file() and f.suffix in (".yaml", ".yml", ".map", ".scen")
    )
    raise MapError(f"no shipped map {name!r}; available: {', '.join(shipped) or '(none)'}")
