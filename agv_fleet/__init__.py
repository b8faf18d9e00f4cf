"""agv_fleet: the ``agv-fleet`` command (plan, bench, up, demo, topic), fleet
files, and the one conversions module between ROS messages and arrays."""
