"""The packages import one way, and no module imports itself back through a
circle: read from the source (every ``import``, also inside functions).

Layers, bottom first:

0. ``agv_common``: numpy and scipy only;
1. ``formation_planner``, ``formation_control``, ``agv_sim``: the pure cores,
   each on ``agv_common`` and numpy/scipy alone (the map readers of
   ``formation_planner.maps`` also read PGM images and YAML: Pillow, PyYAML);
2. ``agv_ros``: the nodes, on the cores and rclpy with its message packages;
3. ``agv_fleet``: the application, on everything.
"""

from __future__ import annotations

import ast
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAYER = {"agv_common": 0, "formation_planner": 1, "formation_control": 1, "agv_sim": 1, "agv_ros": 2,
         "agv_fleet": 3}
#: third-party top-level packages each layer may import (beyond the standard library)
THIRD_PARTY = {
    0: {"numpy", "scipy"},
    1: {"numpy", "scipy"},
    2: {"numpy", "scipy", "rclpy", "builtin_interfaces", "diagnostic_msgs", "geometry_msgs", "nav_msgs",
        "rcl_interfaces", "rosgraph_msgs", "sensor_msgs", "std_msgs", "visualization_msgs", "yaml"},
}
EXTRA = {"formation_planner.maps": {"PIL", "yaml"}}


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for pkg in LAYER:
        for f in (ROOT / pkg).rglob("*.py"):
            rel = f.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _imports(name: str, path: pathlib.Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    found = set()
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)  # `from pkg import module`
    return found


MODULES = _modules()


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_run_downward_only(name):
    layer = LAYER[name.split(".")[0]]
    std = sys.stdlib_module_names
    allowed = set(THIRD_PARTY.get(layer, ())) | next((v for k, v in EXTRA.items() if name.startswith(k)), set())
    for imp in _imports(name, MODULES[name]):
        top = imp.split(".")[0]
        if top in LAYER:
            if top == name.split(".")[0]:
                continue
            assert LAYER[top] < layer or layer == 3, f"{name} (layer {layer}) imports {imp} (layer {LAYER[top]})"
            assert not (layer == 1 and LAYER[top] == 1), f"core {name} imports another core: {imp}"
        elif layer < 3 and top not in std and top != "__future__":
            assert top in allowed, f"{name} (layer {layer}) imports {imp}"


def test_no_import_circle():
    graph = {m: {i for i in _imports(m, p) if i in MODULES and i != m} for m, p in MODULES.items()}
    # a package's __init__ importing its own modules is how Python packages work; the edges that matter
    # are between modules
    graph = {m: {i for i in deps if not m.startswith(i + ".")} for m, deps in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(d):] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_the_layer_table_knows_every_package():
    pkgs = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    assert pkgs == set(LAYER), pkgs
