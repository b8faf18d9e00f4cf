"""Nav2 ``map_server`` maps: YAML + PGM/PNG image, read and written as
``nav2_map_server``'s ``map_io`` does.

The image is written top row first, so :func:`load_nav2_map` flips the rows
(row 0 of a :class:`~formation_planner.maps.LoadedMap` is the bottom) and
:func:`write_nav2_map` flips them back. Every malformed input raises
:class:`~agv_common.errors.MapError` naming the file and the key at fault.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
import yaml
from PIL import Image

from agv_common.errors import MapError
from agv_common.grid import GridMap
from formation_planner.maps.loaded import _FREE, _OCCUPIED, _UNKNOWN, LoadedMap, _read_text

__all__ = ["load_nav2_map", "write_nav2_map"]

_NAV2_MODES = ("trinary", "scale", "raw")


def _number(doc: dict, key: str, where: str) -> float:
    if key not in doc:
        raise MapError(f"{where}: required key '{key}' is missing")
    val = doc[key]
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise MapError(f"{where}: key '{key}' must be a number, got {val!r}")
    return float(val)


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


def write_nav2_map(grid_or_values, yaml_path, image_name: str | None = None, *,
                   resolution: float | None = None,
                   origin: tuple[float, float] | None = None) -> pathlib.Path:
    """Write a map as Nav2 ``map_server`` YAML + binary PGM (P5, trinary),
    or + 8-bit grey PNG when ``image_name`` ends in ``.png`` (same pixel
    values; ``map_server`` reads both, and a large map is far smaller as PNG).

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
    as_png = img_name.lower().endswith(".png")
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
        if as_png:
            Image.fromarray(pix, mode="L").save(ypath.parent / img_name, optimize=True)
        else:
            (ypath.parent / img_name).write_bytes(header + pix.tobytes())
        ypath.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MapError(f"cannot write map {str(ypath)!r}: {exc}") from None
    return ypath
