"""Fixtures for the ROS integration tests.

Isolation: before anything initialises rclpy, this module gives the whole
pytest session its own ``ROS_DOMAIN_ID`` (the first id in 1..101 that no
other process on this machine holds, claimed with a lock file held for the
session: :func:`agv_fleet.processes.claim_domain_id`; set
``AGV_TEST_DOMAIN_ID`` to force one) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=
LOCALHOST``, so parallel runs on one machine never hear each other and no
traffic leaves it. Subprocesses inherit both.

Fixtures
--------
ros_context
    A private, initialised ``rclpy.Context``; shut down after the test.
ros_node
    ``(node, executor)``: a node in ``ros_context`` added to a
    SingleThreadedExecutor; both destroyed after the test.
node_processes
    ``start(module, *args, env=None) -> NodeProcess``; every process started
    is stopped (SIGTERM, then SIGKILL of its process group) after the test.
"""

from __future__ import annotations

import os

from agv_fleet.processes import claim_domain_id  # standard library only: rclpy is not loaded yet

os.environ["ROS_DOMAIN_ID"] = str(claim_domain_id(override=os.environ.get("AGV_TEST_DOMAIN_ID")))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)

import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from agv_fleet.processes import ProcessGroup  # noqa: E402

from .helpers import NodeProcess  # noqa: E402


@pytest.fixture
def ros_context():
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


@pytest.fixture
def ros_node(ros_context, request):
    name = "test_" + "".join(c if c.isalnum() else "_" for c in request.node.name)[:40]
    node = rclpy.create_node(name, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()


@pytest.fixture
def node_processes(tmp_path):
    group = ProcessGroup(grace_s=3.0)

    def start(module: str, *args: str, env: dict[str, str] | None = None) -> NodeProcess:
        n = len(group.children)
        log = tmp_path / f"proc{n}_{module.rsplit('.', 1)[-1]}.log"
        return group.add(f"proc{n}", NodeProcess(module, list(args), log, env=env))

    try:
        yield start
    finally:
        group.stop()
