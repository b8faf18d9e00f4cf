"""Console-script entry points of the three nodes (``agv-sim-node``,
``agv-planner-node``, ``agv-formation-node``, and through them ``ros2
run``): each installs the stop handlers (:mod:`agv_ros.signals`) before it
imports its node module, so a Ctrl-C during start-up is a clean stop too."""

from __future__ import annotations

from agv_ros.signals import install_early

__all__ = ["formation_node", "planner_node", "sim_node"]


def sim_node() -> int:
    """``agv-sim-node``."""
    install_early()
    from agv_ros.sim_node import main

    return main()


def planner_node() -> int:
    """``agv-planner-node``."""
    install_early()
    from agv_ros.planner_node import main

    return main()


def formation_node() -> int:
    """``agv-formation-node``."""
    install_early()
    from agv_ros.formation_node import main

    return main()
