"""agv_sim: kinematic simulation of a fleet of unicycle AGVs with limits,
command time-outs and collision detection. Pure numpy except
:mod:`agv_ros.sim_node`."""
