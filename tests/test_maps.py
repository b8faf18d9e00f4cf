"""Tests of formation_planner.maps: Nav2 and Moving AI loaders, scenarios,
shipped maps and the Nav2 writer."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
from PIL import Image

from agv_common.errors import MapError
from agv_common.grid import GridMap
from formation_planner.maps import (
    LoadedMap,
    load_map,
    load_movingai_map,
    load_nav2_map,
    load_scenarios,
    package_map,
    write_nav2_map,
)

GOOD_YAML = {
    "image": "m.pgm",
    "resolution": "0.05",
    "origin": "[-2.0, 3.5, 0.0]",
    "negate": "0",
    "occupied_thresh": "0.65",
    "free_thresh": "0.25",
}


def write_pgm(path: pathlib.Path, pix) -> None:
    pix = np.asarray(pix, dtype=np.uint8)
    h, w = pix.shape
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + pix.tobytes())


def write_yaml(path: pathlib.Path, entries: dict) -> pathlib.Path:
    path.write_text("".join(f"{k}: {v}\n" for k, v in entries.items()))
    return path


def make_map(tmp_path, pix, **overrides) -> pathlib.Path:
    write_pgm(tmp_path / "m.pgm", pix)
    entries = {**GOOD_YAML, **overrides}
    entries = {k: v for k, v in entries.items() if v is not None}
    return write_yaml(tmp_path / "m.yaml", entries)


# ------------------------------------------------------------ good Nav2 maps
def test_trinary_thresholds_and_row_flip(tmp_path):
    # image top row first: occupied, free(254), 205, mid-grey 128
    pix = [[0, 254, 205, 128], [255, 255, 255, 255]]
    m = load_nav2_map(make_map(tmp_path, pix))
    assert isinstance(m, LoadedMap)
    assert m.values.dtype == np.int8 and m.values.shape == (2, 4)
    # row 0 is the bottom: the image's second row
    np.testing.assert_array_equal(m.values[0], [0, 0, 0, 0])
    # 205 -> p = 50/255 = 0.196 < 0.25 -> free (Nav2's own behaviour); 128 -> p = 0.498 unknown
    np.testing.assert_array_equal(m.values[1], [100, 0, 0, -1])
    assert m.resolution == 0.05
    assert m.origin == (-2.0, 3.5)
    assert m.source.endswith("m.yaml")
    # with free_thresh 0.196 the same 205 pixel is unknown (p = 0.19608 is not < 0.196)
    m2 = load_nav2_map(make_map(tmp_path, pix, free_thresh="0.196"))
    np.testing.assert_array_equal(m2.values[1], [100, 0, -1, -1])


def test_trinary_strict_inequalities(tmp_path):
    # p == occupied_thresh is not occupied; p == free_thresh is not free
    # pixel 51 -> p = 204/255 = 0.8; pixel 204 -> p = 0.2
    m = load_nav2_map(make_map(tmp_path, [[51, 204]], occupied_thresh="0.8", free_thresh="0.2"))
    p = 1.0 - np.array([51, 204]) / 255.0
    expected = np.where(p > 0.8, 100, np.where(p < 0.2, 0, -1))
    np.testing.assert_array_equal(m.values[0], expected)


def test_negate(tmp_path):
    m = load_nav2_map(make_map(tmp_path, [[0, 255, 128]], negate="1"))
    np.testing.assert_array_equal(m.values[0], [0, 100, -1])
    m = load_nav2_map(make_map(tmp_path, [[0, 255, 128]], negate="true"))
    np.testing.assert_array_equal(m.values[0], [0, 100, -1])


def test_negate_defaults_to_zero(tmp_path):
    m = load_nav2_map(make_map(tmp_path, [[0, 255]], negate=None))
    np.testing.assert_array_equal(m.values[0], [100, 0])


def test_scale_mode(tmp_path):
    pix = [[0, 255, 128, 180]]
    m = load_nav2_map(make_map(tmp_path, pix, mode="scale"))
    p = 1.0 - np.array([128, 180]) / 255.0
    mid = np.rint((p - 0.25) / (0.65 - 0.25) * 100.0)
    np.testing.assert_array_equal(m.values[0], [100, 0, mid[0], mid[1]])
    assert m.values[0, 2] == 62 and m.values[0, 3] == 11


def test_scale_mode_png_alpha_is_unknown(tmp_path):
    rgba = np.zeros((1, 3, 4), np.uint8)
    rgba[0, 0] = (255, 255, 255, 255)  # opaque white: free
    rgba[0, 1] = (255, 255, 255, 100)  # translucent: unknown in scale mode
    rgba[0, 2] = (0, 0, 0, 255)  # opaque black: occupied
    Image.fromarray(rgba, "RGBA").save(tmp_path / "a.png")
    y = write_yaml(tmp_path / "a.yaml", {**GOOD_YAML, "image": "a.png", "mode": "scale"})
    np.testing.assert_array_equal(load_nav2_map(y).values[0], [0, -1, 100])
    # trinary mode averages alpha in: (255*3 + 100)/4/255 = 0.848 -> p = 0.152 free
    y = write_yaml(tmp_path / "b.yaml", {**GOOD_YAML, "image": "a.png", "mode": "trinary"})
    np.testing.assert_array_equal(load_nav2_map(y).values[0], [0, 0, 100])


def test_raw_mode(tmp_path):
    m = load_nav2_map(make_map(tmp_path, [[0, 50, 100, 101, 255]], mode="raw", negate="1"))
    np.testing.assert_array_equal(m.values[0], [0, 50, 100, -1, -1])


def test_png_rgb_and_ascii_pgm(tmp_path):
    rgb = np.array([[[0, 0, 0], [255, 255, 255]], [[250, 250, 250], [10, 20, 30]]], np.uint8)
    Image.fromarray(rgb, "RGB").save(tmp_path / "c.png")
    y = write_yaml(tmp_path / "c.yaml", {**GOOD_YAML, "image": "c.png"})
    np.testing.assert_array_equal(load_nav2_map(y).values, [[0, 100], [100, 0]])
    (tmp_path / "d.pgm").write_text("P2\n# comment\n3 1\n255\n0 254 128\n")
    y = write_yaml(tmp_path / "d.yaml", {**GOOD_YAML, "image": "d.pgm"})
    np.testing.assert_array_equal(load_nav2_map(y).values, [[100, 0, -1]])


def test_pgm_other_maxval(tmp_path):
    # maxval 100: 100 is white (free), 0 black (occupied); 16-bit maxval 65535 likewise
    (tmp_path / "f.pgm").write_bytes(b"P5\n3 1\n100\n" + bytes([0, 100, 50]))
    y = write_yaml(tmp_path / "f.yaml", {**GOOD_YAML, "image": "f.pgm"})
    np.testing.assert_array_equal(load_nav2_map(y).values, [[100, 0, -1]])
    data = np.array([0, 65535, 30000], ">u2").tobytes()
    (tmp_path / "g.pgm").write_bytes(b"P5\n3 1\n65535\n" + data)
    y = write_yaml(tmp_path / "g.yaml", {**GOOD_YAML, "image": "g.pgm"})
    np.testing.assert_array_equal(load_nav2_map(y).values, [[100, 0, -1]])


def test_absolute_image_path(tmp_path):
    sub = tmp_path / "sub"
    sub.mkdir()
    write_pgm(sub / "abs.pgm", [[0]])
    y = write_yaml(tmp_path / "e.yaml", {**GOOD_YAML, "image": str(sub / "abs.pgm")})
    assert load_nav2_map(y).values[0, 0] == 100


def test_grid_unknown_handling(tmp_path):
    m = load_nav2_map(make_map(tmp_path, [[0, 254, 128]]))
    g = m.grid()
    assert isinstance(g, GridMap)
    np.testing.assert_array_equal(g.occupied[0], [True, False, True])
    np.testing.assert_array_equal(m.grid(allow_unknown=True).occupied[0], [True, False, False])
    assert g.resolution == 0.05 and g.origin == (-2.0, 3.5)


def test_grid_scale_values_follow_lethal_threshold(tmp_path):
    m = load_nav2_map(make_map(tmp_path, [[128]], mode="scale"))  # value 62
    assert not m.grid().occupied[0, 0]
    assert m.grid(lethal_threshold=50).occupied[0, 0]


def test_values_read_only(tmp_path):
    m = load_nav2_map(make_map(tmp_path, [[0]]))
    with pytest.raises(ValueError):
        m.values[0, 0] = 5


# ------------------------------------------------------------ broken Nav2 maps
BROKEN_YAML = [
    # (overrides, words the message must contain)
    (dict(image=None), "'image'"),
    (dict(resolution=None), "'resolution'"),
    (dict(origin=None), "'origin'"),
    (dict(occupied_thresh=None), "'occupied_thresh'"),
    (dict(free_thresh=None), "'free_thresh'"),
    (dict(image="''"), "'image'"),
    (dict(image="[1, 2]"), "'image'"),
    (dict(resolution="abc"), "'resolution'"),
    (dict(resolution="true"), "'resolution'"),
    (dict(resolution="0"), "'resolution'"),
    (dict(resolution="-0.5"), "'resolution'"),
    (dict(resolution=".inf"), "'resolution'"),
    (dict(resolution=".nan"), "'resolution'"),
    (dict(origin="[0.0, 0.0]"), "'origin'"),
    (dict(origin="[0.0, 0.0, 0.0, 0.0]"), "'origin'"),
    (dict(origin="3.0"), "'origin'"),
    (dict(origin="[a, 0.0, 0.0]"), "'origin'"),
    (dict(origin="[.nan, 0.0, 0.0]"), "'origin'"),
    (dict(origin="[0.0, .inf, 0.0]"), "'origin'"),
    (dict(origin="[0.0, 0.0, -.inf]"), "'origin'"),
    (dict(origin="[0.0, 0.0, 0.5]"), "rotated"),
    (dict(occupied_thresh="high"), "'occupied_thresh'"),
    (dict(free_thresh="[0.1]"), "'free_thresh'"),
    (dict(free_thresh="0.7"), "'free_thresh'"),
    (dict(free_thresh="0.65"), "'free_thresh'"),
    (dict(occupied_thresh="1.5"), "'occupied_thresh'"),
    (dict(free_thresh="-0.1"), "'free_thresh'"),
    (dict(mode="fancy"), "'mode'"),
    (dict(mode="3"), "'mode'"),
    (dict(negate="2"), "'negate'"),
    (dict(negate="0.5"), "'negate'"),
    (dict(negate="maybe"), "'negate'"),
    (dict(image="missing.pgm"), "'image'"),
]


@pytest.mark.parametrize(("overrides", "words"), BROKEN_YAML)
def test_broken_nav2_yaml(tmp_path, overrides, words):
    y = make_map(tmp_path, [[0, 254]], **overrides)
    with pytest.raises(MapError) as info:
        load_nav2_map(y)
    assert words in str(info.value)
    assert type(info.value) is MapError


@pytest.mark.parametrize(
    ("text", "words"),
    [("- a\n- b\n", "mapping"), ("", "mapping"), ("just a string\n", "mapping"),
     ("image: [unclosed\n", "YAML"), ("a: b: c\n", "YAML")],
)
def test_yaml_not_a_mapping(tmp_path, text, words):
    y = tmp_path / "bad.yaml"
    y.write_text(text)
    with pytest.raises(MapError, match=words):
        load_nav2_map(y)


@pytest.mark.parametrize(
    "content",
    [b"not an image at all", b"P5\n10 10\n255\n\x00\x01", b"", b"\x89PNG\r\n\x1a\n garbage"],
)
def test_corrupt_image(tmp_path, content):
    (tmp_path / "m.pgm").write_bytes(content)
    y = write_yaml(tmp_path / "m.yaml", GOOD_YAML)
    with pytest.raises(MapError, match="'image'"):
        load_nav2_map(y)


@pytest.mark.parametrize("fmt", ["pgm", "png"])
def test_damaged_images_raise_only_map_error(tmp_path, fmt):
    rng = np.random.default_rng(99)
    pix = (rng.random((12, 9)) < 0.5).astype(np.uint8) * 254
    Image.fromarray(pix, "L").save(tmp_path / f"ok.{fmt}")
    good = (tmp_path / f"ok.{fmt}").read_bytes()
    y = write_yaml(tmp_path / "m.yaml", {**GOOD_YAML, "image": f"m.{fmt}"})
    for _ in range(60):
        data = bytearray(good)
        how = rng.integers(3)
        if how == 0:  # truncate
            data = data[: int(rng.integers(0, len(data)))]
        elif how == 1:  # flip bytes
            for i in rng.integers(0, len(data), size=int(rng.integers(1, 8))):
                data[i] = int(rng.integers(0, 256))
        else:  # insert garbage
            i = int(rng.integers(0, len(data)))
            data[i:i] = rng.integers(0, 256, size=int(rng.integers(1, 20))).astype(np.uint8).tobytes()
        (tmp_path / f"m.{fmt}").write_bytes(bytes(data))
        try:
            m = load_nav2_map(y)
        except MapError:
            continue
        assert m.values.ndim == 2


def test_mutated_yaml_raises_only_map_error(tmp_path):
    rng = np.random.default_rng(5)
    write_pgm(tmp_path / "m.pgm", [[0, 254]])
    text = "".join(f"{k}: {v}\n" for k, v in GOOD_YAML.items()) + "mode: scale\n"
    alphabet = list("[]{}:,-'\"\n #&*!|>%@`0123456789.abcxyz")
    for _ in range(200):
        t = list(text)
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(0, len(t)))
            if rng.random() < 0.5:
                t[i] = str(rng.choice(alphabet))
            else:
                del t[i]
        (tmp_path / "m.yaml").write_text("".join(t))
        try:
            load_nav2_map(tmp_path / "m.yaml")
        except MapError:
            pass


def test_missing_yaml_file(tmp_path):
    with pytest.raises(MapError, match="does not exist"):
        load_nav2_map(tmp_path / "nope.yaml")
    with pytest.raises(MapError, match="does not exist"):
        load_map(tmp_path / "nope.map")


def test_unknown_extension(tmp_path):
    (tmp_path / "map.txt").write_text("not a map\n")
    with pytest.raises(MapError, match="unknown map format"):
        load_map(tmp_path / "map.txt")


def test_missing_file_is_named(tmp_path):
    with pytest.raises(MapError, match="does not exist"):
        load_map(tmp_path / "missing.yaml")
    with pytest.raises(MapError, match="neither a map file"):
        load_map("no-such-shipped-map")


# ---------------------------------------------------------------- Moving AI
def test_movingai_row_flip(tmp_path):
    p = tmp_path / "t.map"
    p.write_text("type octile\nheight 3\nwidth 4\nmap\n@...\n.T..\nGSW.\n")
    m = load_movingai_map(p)
    assert m.resolution == 1.0 and m.origin == (0.0, 0.0)
    # GridMap cell (0, H-1) is the file's top-left character '@'
    assert m.values[2, 0] == 100
    np.testing.assert_array_equal(m.values, [[0, 0, 100, 0], [0, 100, 0, 0], [100, 0, 0, 0]])
    g = load_map(p).grid()
    assert not g.is_free(0, 2) and g.is_free(1, 2) and not g.is_free(1, 1)


def test_movingai_shipped_maze_top_left():
    m = load_map(package_map("benchmarks/movingai/maze-32-32-2.map"))
    assert m.values.shape == (32, 32)
    lines = package_map("benchmarks/movingai/maze-32-32-2.map").read_text().splitlines()
    top = lines[4]
    np.testing.assert_array_equal(m.values[31] == 100, [c == "@" for c in top])
    bottom = lines[4 + 31]
    np.testing.assert_array_equal(m.values[0] == 100, [c == "@" for c in bottom])


def test_movingai_crlf(tmp_path):
    p = tmp_path / "crlf.map"
    p.write_bytes(b"type octile\r\nheight 1\r\nwidth 2\r\nmap\r\n.@\r\n")
    np.testing.assert_array_equal(load_movingai_map(p).values, [[0, 100]])


BROKEN_MAI = [
    ("typ octile\nheight 1\nwidth 2\nmap\n..\n", "line 1"),
    ("", "line 1"),
    ("type octile\nheigth 1\nwidth 2\nmap\n..\n", "line 2"),
    ("type octile\nheight one\nwidth 2\nmap\n..\n", "line 2"),
    ("type octile\nheight 0\nwidth 2\nmap\n", "line 2"),
    ("type octile\nheight 1\nwidth -2\nmap\n..\n", "line 3"),
    ("type octile\nheight 1\n", "line 3"),
    ("type octile\nheight 1\nwidth 2\nmapp\n..\n", "line 4"),
    ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", "height 3"),
    ("type octile\nheight 1\nwidth 2\nmap\n..\n..\n", "height 1"),
    ("type octile\nheight 2\nwidth 2\nmap\n..\n...\n", "line 6"),
    ("type octile\nheight 2\nwidth 2\nmap\n..\n.\n", "line 6"),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n", "line 6, column 2"),
    ("type octile\nheight 1\nwidth 2\nmap\n.\u00e9\n", "line 5"),
]


@pytest.mark.parametrize(("text", "words"), BROKEN_MAI)
def test_broken_movingai(tmp_path, text, words):
    p = tmp_path / "bad.map"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(MapError) as info:
        load_movingai_map(p)
    assert words in str(info.value)


def test_movingai_not_utf8(tmp_path):
    p = tmp_path / "bin.map"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(MapError):
        load_movingai_map(p)


# ---------------------------------------------------------------- scenarios
def test_scenarios_parsed():
    scen = load_scenarios(package_map("benchmarks/movingai/random-32-32-10-random-1.scen"))
    assert len(scen) == 461
    s = scen[0]  # 3  random-32-32-10.map  32 32  11 6  7 18  13.65685425
    assert s.bucket == 3 and s.map_name == "random-32-32-10.map"
    assert (s.width, s.height) == (32, 32)
    assert s.start_cell == (11, 32 - 1 - 6) and s.goal_cell == (7, 32 - 1 - 18)
    assert s.start_xy == (11.5, 25.5) and s.goal_xy == (7.5, 13.5)
    np.testing.assert_allclose(s.optimal_length, 13.65685425)
    # every start and goal is free on the map
    g = load_map(package_map("benchmarks/movingai/random-32-32-10.map")).grid()
    assert all(g.is_free(*sc.start_cell) and g.is_free(*sc.goal_cell) for sc in scen)


@pytest.mark.parametrize(
    ("text", "words"),
    [("1\tm.map\t4\t4\t0\t0\t1\t1\t1.4\n", "line 1"),
     ("version 1\n1\tm.map\t4\t4\t0\t0\t1\n", "line 2"),
     ("version 1\n1\tm.map\t4\t4\t0\t0\t1\t1\tx\n", "line 2"),
     ("version 1\n\n1\tm.map\t4\t4\t0\t9\t1\t1\t1.4\n", "line 3")],
)
def test_broken_scenarios(tmp_path, text, words):
    p = tmp_path / "s.scen"
    p.write_text(text)
    with pytest.raises(MapError, match=words):
        load_scenarios(p)


# ------------------------------------------------------------- shipped maps
def test_package_map():
    w = package_map("warehouse")
    assert w.name == "warehouse.yaml" and w.is_file()
    assert package_map("warehouse.yaml") == w
    assert package_map("benchmarks/movingai/maze-32-32-2.map").is_file()
    assert package_map("benchmarks/paper/paper-simple-10x10").name == "paper-simple-10x10.map"
    with pytest.raises(MapError) as info:
        package_map("nowhere")
    assert "warehouse.yaml" in str(info.value)
    assert "benchmarks/movingai/maze-32-32-2.map" in str(info.value)
    with pytest.raises(MapError):
        package_map("../grid.py")


def test_warehouse_loads():
    m = load_map(package_map("warehouse"))
    assert m.values.shape == (50, 50)
    assert m.resolution == 1.0 and m.origin == (0.0, 0.0)
    assert set(np.unique(m.values)) == {0, 100}


# ------------------------------------------------------------------- writer
def test_write_round_trip_values(tmp_path):
    vals = np.array([[0, 100, -1], [100, 0, 0]], np.int8)
    y = write_nav2_map(vals, tmp_path / "out" / "w.yaml", resolution=0.1, origin=(1.0, -2.0))
    assert (tmp_path / "out" / "w.pgm").read_bytes().startswith(b"P5\n3 2\n255\n")
    m = load_nav2_map(y)
    np.testing.assert_array_equal(m.values, vals)
    assert m.resolution == 0.1 and m.origin == (1.0, -2.0)


def test_write_round_trip_grid(tmp_path):
    rng = np.random.default_rng(7)
    g = GridMap(rng.random((9, 13)) < 0.3, resolution=0.05, origin=(-2.0, 3.0))
    m = load_map(write_nav2_map(g, tmp_path / "g.yaml", "img.pgm"))
    g2 = m.grid()
    np.testing.assert_array_equal(g2.occupied, g.occupied)
    assert g2.resolution == g.resolution and g2.origin == g.origin
    # the image is written top row first
    with Image.open(tmp_path / "img.pgm") as im:
        pix = np.asarray(im)
    np.testing.assert_array_equal(pix == 0, g.occupied[::-1])


def test_write_is_deterministic(tmp_path):
    g = GridMap(np.eye(4, dtype=bool))
    write_nav2_map(g, tmp_path / "one" / "a.yaml")
    write_nav2_map(g, tmp_path / "two" / "a.yaml")
    for name in ("a.yaml", "a.pgm"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    assert "image: a.pgm" in (tmp_path / "one" / "a.yaml").read_text()


def test_write_rejects_bad_input(tmp_path):
    with pytest.raises(MapError):
        write_nav2_map(np.zeros(3), tmp_path / "x.yaml")
    with pytest.raises(MapError):
        write_nav2_map(np.zeros((2, 2)), tmp_path / "x.yaml", resolution=0.0)


def test_write_nav2_map_as_png_reads_back_the_same_values(tmp_path):
    vals = np.array([[0, 100, -1], [100, 0, 0]], dtype=int)
    y = write_nav2_map(vals, tmp_path / "m.yaml", "m.png", resolution=0.05, origin=(1.0, -2.0))
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    back = load_map(y)
    np.testing.assert_array_equal(back.values, vals)
    assert (back.resolution, tuple(back.origin[:2])) == (0.05, (1.0, -2.0))
