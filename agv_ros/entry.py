"""Console-script entry points of the three nodes (``agv-sim-node``,
``agv-planner-node``, ``agv-formation-node``, and through them ``ros2
run``): each installs the stop handlers (:mod:`agv_ros.signals`) before it
imports its node module, so a Ctrl-C during start-up is a clean stop too, and
gives numpy one BLAS thread unless the environment says otherwise
(:func:`node_blas_threads`), as ``agv-fleet`` gives the nodes it starts."""

from __future__ import annotations

import os
from collections.abc import MutableMapping

from agv_ros.signals import install_early

__all__ = ["NODE_BLAS_THREADS", "formation_node", "node_blas_threads", "planner_node", "sim_node"]

#: OpenBLAS threads of a node process unless ``OPENBLAS_NUM_THREADS`` is set: a
#: node's matrices are a few rows each, where a second thread only costs CPU
#: (BENCHMARKS.md section 8: the safety layer's share of a 100-AGV step, 7 %
#: with one thread, 30 % with numpy's own choice of two on 2 cores).
NODE_BLAS_THREADS = "1"


def node_blas_threads(env: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Set ``OPENBLAS_NUM_THREADS`` to :data:`NODE_BLAS_THREADS` in ``env``
    unless it is set; returns ``env``. Only before numpy is first imported
    does it act on the process itself."""
    env.setdefault("OPENBLAS_NUM_THREADS", NODE_BLAS_THREADS)
    return env


def sim_node() -> int:
    """``agv-sim-node``."""
    install_early()
    node_blas_threads(os.environ)
    from agv_ros.sim_node import main

    return main()


def planner_node() -> int:
    """``agv-planner-node``."""
    install_early()
    node_blas_threads(os.environ)
    from agv_ros.planner_node import main

    return main()


def formation_node() -> int:
    """``agv-formation-node``."""
    install_early()
    node_blas_threads(os.environ)
    from agv_ros.formation_node import main

    return main()
