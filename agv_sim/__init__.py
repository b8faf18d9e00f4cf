"""agv_sim: kinematic simulation of a fleet of unicycle AGVs with limits,
command time-outs, collision detection, parked obstacles and a simulated 2-D
range sensor (:mod:`agv_sim.scan`). Pure numpy and scipy; the ROS node is
:mod:`agv_ros.sim_node`."""
