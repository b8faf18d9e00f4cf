"""formation_planner: grid maps, improved APF, classical and improved ACO,
an exact reference planner and path post-processing (Liang et al. 2022,
sections 2-3). Pure numpy/scipy: nothing here imports rclpy except
:mod:`agv_ros.planner_node`."""
