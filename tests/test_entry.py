"""The nodes' console scripts (``agv_ros.entry``): one BLAS thread unless the user set it, before the node's module."""

from __future__ import annotations

import os
import sys
import types

import pytest

from agv_ros import entry


def test_node_blas_threads_sets_one_thread_unless_given():
    assert entry.node_blas_threads({})["OPENBLAS_NUM_THREADS"] == entry.NODE_BLAS_THREADS == "1"
    assert entry.node_blas_threads({"OPENBLAS_NUM_THREADS": "4"})["OPENBLAS_NUM_THREADS"] == "4"


@pytest.mark.parametrize("script", ["sim_node", "planner_node", "formation_node"])
def test_each_console_script_sets_it_before_importing_its_node(script, monkeypatch):
    seen = {}

    def main() -> int:  # what the node's module would see of the environment when it imports numpy
        seen["threads"] = os.environ.get("OPENBLAS_NUM_THREADS")
        return 0

    fake = types.ModuleType(f"agv_ros.{script}")
    fake.main = main
    monkeypatch.setitem(sys.modules, f"agv_ros.{script}", fake)  # the import inside the entry point finds it
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setattr(entry, "install_early", lambda: None)  # no stop handlers in the test process
    assert getattr(entry, script)() == 0
    assert seen["threads"] == "1"
