"""The ROS 2 layer: the three nodes and what they share.

* :mod:`agv_ros.conversions` every message <-> array function;
* :mod:`agv_ros.qos` the QoS profiles;
* :mod:`agv_ros.runtime` how a node process starts, spins and stops;
* :mod:`agv_ros.planner_node`, :mod:`agv_ros.formation_node`,
  :mod:`agv_ros.sim_node` the nodes, each wiring one pure core of
  :mod:`formation_planner`, :mod:`formation_control` or :mod:`agv_sim` to
  topics and parameters.

Imports the cores and :mod:`agv_common`, never :mod:`agv_fleet`.
"""
