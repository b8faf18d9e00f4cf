"""Scheduling of the whole suite over pytest-xdist workers.

``./run test`` runs every test in one pytest session with ``--dist loadgroup``
and one worker more than the machine has cores. Two kinds of tests must not
be spread over workers, and this hook groups them (``xdist_group``; without
xdist the marks do nothing):

``ros``
    Every test under ``tests/ros``: they start node processes of their own,
    and one at a time they share neither CPU nor discovery traffic with each
    other. One worker runs them all in order (it mostly waits for its node
    processes) while the others run the tests without ROS.
``<module>::<fixture>``
    The tests of one module-scoped fixture (a set of offline closed-loop
    runs, up to a minute each): on one worker the fixture is computed once,
    on two it would be computed twice.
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
