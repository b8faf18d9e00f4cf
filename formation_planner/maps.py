"""Map files: Nav2 ``map_server`` YAML + image, Moving AI ``.map`` and ``.scen``.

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

import math
import pathlib
from dataclasses import dataclass
from importlib import resources

import numpy as np
import yaml
from PIL import Image

from agv_common.errors import MapError
from agv_common.grid import GridMap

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

#: Moving AI characters that a ground robot may enter.
MOVINGAI_FREE = ".GS"
#: Moving AI characters that block (out of bounds, trees, water).
MOVINGAI_BLOCKED = "@OTW"

_NAV2_MODES = ("trinary", "scale", "raw")
_FREE, _OCCUPIED, _UNKNOWN = 0, 100, -1


@dataclass(frozen=True, eq=False)
class LoadedMap:
    """A map as read from disk.

    Attributes
    ----------
    values : numpy.ndarray of int8, shape (height, width)
        OccupancyGrid values, row 0 the bottom row; read-only.
    resolution : float
        Cell side in metres.
    origin : tuple of float
        World (x, y) in metres of the lower-left corner of cell (0, 0).
    source : str
        Path of the file the map came from (empty for an in-memory map).
    """

    values: np.ndarray
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    source: str = ""

    def __post_init__(self) -> None:
        vals = np.array(self.values, dtype=np.int8, copy=True)
        if vals.ndim != 2 or vals.size == 0:
            raise MapError(f"map values must be a non-empty 2-D array, got shape {vals.shape}")
        vals.setflags(write=False)
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.values.shape[0])

    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.values.shape[1])

    def grid(self, allow_unknown: bool = False, lethal_threshold: int = 100) -> GridMap:
        """The occupancy grid planners work on.

        Parameters
        ----------
        allow_unknown : bool
            When False (default) unknown cells (-1) count as occupied, as in
            Nav2 planners with ``allow_unknown: false``.
        lethal_threshold : int
            A known cell is occupied when its value is at least this (default
            100, Nav2's static layer default); values below count as free.

        Returns
        -------
        GridMap
        """
        thr = int(lethal_threshold)
        if not 1 <= thr <= 100:
            raise MapError(f"lethal_threshold must be in 1..100, got {lethal_threshold!r}")
        vals = self.values
        occ = vals >= thr
        if not allow_unknown:
            occ = occ | (vals < 0)
        return GridMap(occ, self.resolution, self.origin)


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


# --------------------------------------------------------------------- Nav2
def _number(doc: dict, key: str, where: str) -> float:
    if key not in doc:
        raise MapError(f"{where}: required key '{key}' is missing")
    val = doc[key]
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise MapError(f"{where}: key '{key}' must be a number, got {val!r}")
    return float(val)


def _read_text(path: pathlib.Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError(f"map file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"cannot read map file {str(path)!r}: {exc}") from None


def _read_yaml(path: pathlib.Path) -> dict:
    text = _read_text(path)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MapError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise MapError(f"{path}: the map YAML must be a mapping of keys, got {type(doc).__name__}")
    return doc


def _image_shade(img_path: pathlib.Path, mode: str, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Brightness in [0, 1] of every pixel (top row first) as Nav2 computes it,
    and a mask of pixels that are not fully opaque."""
    try:
        with Image.open(img_path) as img:
            img.load()
            im = img
            if im.mode in ("P", "PA"):
                im = im.convert("RGBA")
            elif im.mode == "1":
                im = im.convert("L")
            elif im.mode not in ("L", "LA", "RGB", "RGBA") and not im.mode.startswith("I"):
                im = im.convert("RGB")
            arr = np.asarray(im)
            pil_mode = im.mode
    except FileNotFoundError:
        raise MapError(f"{where}: key 'image': file {str(img_path)!r} does not exist") from None
    except Exception as exc:  # any decoder failure means a bad image file
        # (Pillow raises OSError, ValueError, SyntaxError, EOFError, struct.error,
        # DecompressionBombError, ... depending on the format and the damage)
        raise MapError(
            f"{where}: key 'image': cannot read image {str(img_path)!r}: {exc}"
        ) from None
    arr = np.asarray(arr)
    if arr.ndim not in (2, 3) or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise MapError(f"{where}: key 'image': image {str(img_path)!r} has no pixels")
    if pil_mode.startswith("I"):
        # 16-bit greyscale (PGM with maxval > 255): Pillow scales it to 0..65535.
        return np.clip(arr.astype(float) / 65535.0, 0.0, 1.0), np.zeros(arr.shape, bool)
    a = arr.astype(float)
    if a.ndim == 2:  # L
        return a / 255.0, np.zeros(a.shape, bool)
    n = a.shape[2]
    if n == 2:  # LA
        colour, alpha = a[..., :1].repeat(3, axis=2), a[..., 1]
    elif n == 3:  # RGB
        colour, alpha = a, None
    elif n == 4:  # RGBA
        colour, alpha = a[..., :3], a[..., 3]
    else:
        raise MapError(f"{where}: key 'image': unsupported image mode {pil_mode!r}")
    if alpha is not None and mode == "trinary":
        # Nav2 averages the (non-inverted) alpha in with the colour channels.
        shade = (colour.sum(axis=2) + alpha) / 4.0 / 255.0
    else:
        shade = colour.sum(axis=2) / 3.0 / 255.0
    translucent = np.zeros(shade.shape, bool) if alpha is None else alpha < 255
    return shade, translucent


def load_nav2_map(yaml_path) -> LoadedMap:
    """Load a Nav2 ``map_server`` map (YAML + PGM/PNG image).

    Follows ``nav2_map_server``'s ``map_io`` exactly: with the pixel
    brightness ``shade`` in [0, 1] (mean of the colour channels),
    ``p = 1 - shade`` (or ``shade`` when ``negate``); in *trinary* mode
    ``p > occupied_thresh`` is 100, ``p < free_thresh`` is 0 and anything
    else -1; *scale* maps the in-between linearly to 0..100 (rounded) and
    treats translucent pixels as unknown; *raw* uses ``round(255 * shade)``
    itself when it lies in 0..100 and -1 otherwise (``negate`` ignored).

    Parameters
    ----------
    yaml_path : str or path-like
        The map's YAML file. ``image`` is relative to its folder unless
        absolute.

    Returns
    -------
    LoadedMap

    Raises
    ------
    MapError
        For a missing or unreadable file, a missing or malformed key
        (``image``, ``resolution``, ``origin``, ``occupied_thresh``,
        ``free_thresh``, ``negate``, ``mode``), a rotated origin, or an
        unreadable image; the message names the key.
    """
    path = pathlib.Path(yaml_path)
    where = str(path)
    doc = _read_yaml(path)

    if "image" not in doc:
        raise MapError(f"{where}: required key 'image' is missing")
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{where}: key 'image' must be a non-empty file name, got {image!r}")
    img_path = pathlib.Path(image)
    if not img_path.is_absolute():
        img_path = path.parent / img_path

    resolution = _number(doc, "resolution", where)
    if not math.isfinite(resolution) or resolution <= 0.0:
        raise MapError(f"{where}: key 'resolution' must be a finite number > 0, got {resolution!r}")

    if "origin" not in doc:
        raise MapError(f"{where}: required key 'origin' is missing")
    origin = doc["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise MapError(f"{where}: key 'origin' must be a list [x, y, yaw] of 3 numbers, got {origin!r}")
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in origin):
        raise MapError(f"{where}: key 'origin' must hold 3 numbers, got {origin!r}")
    ox, oy, yaw = (float(v) for v in origin)
    if not all(math.isfinite(v) for v in (ox, oy, yaw)):
        raise MapError(f"{where}: key 'origin' must hold finite numbers, got {origin!r}")
    if yaw != 0.0:
        raise MapError(
            f"{where}: key 'origin' has yaw {yaw!r}; rotated maps are unsupported (yaw must be 0)"
        )

    thresholds = {}
    for key in ("occupied_thresh", "free_thresh"):
        v = _number(doc, key, where)
        if not 0.0 <= v <= 1.0:
            raise MapError(f"{where}: key '{key}' must lie in [0, 1], got {v!r}")
        thresholds[key] = v
    occ_t, free_t = thresholds["occupied_thresh"], thresholds["free_thresh"]
    if free_t >= occ_t:
        raise MapError(
            f"{where}: key 'free_thresh' ({free_t!r}) must be smaller than "
            f"'occupied_thresh' ({occ_t!r})"
        )

    negate = doc.get("negate", 0)
    if isinstance(negate, bool) or (isinstance(negate, int) and negate in (0, 1)):
        negate = bool(negate)
    else:
        raise MapError(f"{where}: key 'negate' must be 0 or 1, got {negate!r}")

    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode.strip().lower() not in _NAV2_MODES:
        raise MapError(f"{where}: key 'mode' must be one of {', '.join(_NAV2_MODES)}; got {mode!r}")
    mode = mode.strip().lower()

    shade, translucent = _image_shade(img_path, mode, where)
    if mode == "raw":
        raw = np.round(shade * 255.0)
        vals = np.where((raw >= 0) & (raw <= 100), raw, _UNKNOWN)
    else:
        p = shade if negate else 1.0 - shade
        if mode == "trinary":
            vals = np.full(p.shape, _UNKNOWN, dtype=float)
        else:
            vals = np.rint((p - free_t) / (occ_t - free_t) * 100.0)
        vals = np.where(p < free_t, _FREE, vals)
        vals = np.where(p > occ_t, _OCCUPIED, vals)
        if mode == "scale":
            vals = np.where(translucent, _UNKNOWN, vals)
    vals = vals.astype(np.int8)[::-1]  # image top row -> map top row (row 0 = bottom)
    return LoadedMap(vals, resolution, (ox, oy), where)


# ----------------------------------------------------------------- Moving AI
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


# ------------------------------------------------------------------ dispatch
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


# -------------------------------------------------------------------- writer
def write_nav2_map(grid_or_values, yaml_path, image_name: str | None = None, *,
                   resolution: float | None = None,
                   origin: tuple[float, float] | None = None) -> pathlib.Path:
    """Write a map as Nav2 ``map_server`` YAML + binary PGM (P5, trinary).

    Pixels are written as Nav2's ``map_saver`` does: free 254, occupied 0,
    unknown 205, with ``occupied_thresh 0.65`` and ``free_thresh 0.196``, so
    :func:`load_nav2_map` reads back the same values (0 / 100 / -1; values
    1..99 are written as free below 20, occupied from 65, unknown between).

    Parameters
    ----------
    grid_or_values : GridMap, LoadedMap or array_like of int, shape (H, W)
        What to write; an array uses OccupancyGrid values, row 0 the bottom.
    yaml_path : str or path-like
        YAML file to write; the image goes beside it.
    image_name : str, optional
        Image file name (default: the YAML's stem + ``.pgm``).
    resolution, origin : optional
        Override (or, for a bare array, give; default 1.0 and (0, 0)).

    Returns
    -------
    pathlib.Path
        The YAML path.
    """
    if isinstance(grid_or_values, GridMap):
        vals = np.where(grid_or_values.occupied, _OCCUPIED, _FREE)
        res, org = grid_or_values.resolution, grid_or_values.origin
    elif isinstance(grid_or_values, LoadedMap):
        vals = grid_or_values.values.astype(int)
        res, org = grid_or_values.resolution, grid_or_values.origin
    else:
        vals = np.asarray(grid_or_values)
        if vals.dtype == bool:
            vals = np.where(vals, _OCCUPIED, _FREE)
        res, org = 1.0, (0.0, 0.0)
    if resolution is not None:
        res = resolution
    if origin is not None:
        org = origin
    vals = np.asarray(vals)
    if vals.ndim != 2 or vals.size == 0 or not np.issubdtype(vals.dtype, np.number):
        raise MapError(f"map values must be a non-empty 2-D numeric array, got shape {vals.shape}")
    vals = vals.astype(int)
    res = float(res)
    if not math.isfinite(res) or res <= 0:
        raise MapError(f"resolution must be a finite number > 0, got {res!r}")
    ox, oy = (float(v) for v in org)
    if not (math.isfinite(ox) and math.isfinite(oy)):
        raise MapError(f"origin must be finite, got {org!r}")

    ypath = pathlib.Path(yaml_path)
    img_name = image_name or (ypath.stem + ".pgm")
    pix = np.full(vals.shape, 205, dtype=np.uint8)
    pix[(vals >= 0) & (vals < 20)] = 254
    pix[(vals >= 65) & (vals <= 100)] = 0
    pix = pix[::-1]  # row 0 of the image is the map's top
    h, w = pix.shape
    header = f"P5\n{w} {h}\n255\n".encode("ascii")
    text = (
        f"image: {img_name}\n"
        "mode: trinary\n"
        f"resolution: {res!r}\n"
        f"origin: [{ox!r}, {oy!r}, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
    try:
        ypath.parent.mkdir(parents=True, exist_ok=True)
        (ypath.parent / img_name).write_bytes(header + pix.tobytes())
        ypath.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MapError(f"cannot write map {str(ypath)!r}: {exc}") from None
    return ypath
