"""Scheduling of the whole suite over pytest-xdist workers.

``./run test`` runs the tests without ROS with ``--dist loadgroup``, one
worker per core, and then the ROS tests in one process of their own. Tests
that must not be spread over workers are grouped here (``xdist_group``;
without xdist the marks do nothing):

``ros``
    Every test under ``tests/ros``, should they run under xdist: they start
    node processes of their own and run one at a time. (Beside the other
    tests, on a 2-core machine, CPU-starved node processes missed their stop
    deadline and the demo's recorder missed odometry steps: ``./run test``
    runs them alone.)
``<module>::<fixture>``
    The tests of one module-scoped fixture (a set of offline closed-loop
    runs, up to a minute each): on one worker the fixture is computed once;
    spread one by one (pytest-xdist's default) over two workers it may be
    computed on both.
"""

from __future__ import annotations

import pathlib

import pytest

ROS_DIR = pathlib.Path(__file__).parent / "ros"


def _module_fixture(item: pytest.Item) -> str | None:
    """The first module-scoped fixture a test uses (None if none)."""
    info = getattr(item, "_fixtureinfo", None)
    for name in getattr(item, "fixturenames", ()):
        defs = info.name2fixturedefs.get(name) if info is not None else None
        if defs and defs[-1].scope == "module":
            return name
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        path = pathlib.Path(str(item.path))
        if ROS_DIR in path.parents:
            item.add_marker(pytest.mark.xdist_group("ros"))
            continue
        fixture = _module_fixture(item)
        if fixture is not None:
            item.add_marker(pytest.mark.xdist_group(f"{path.stem}::{fixture}"))
