"""formation_control: communication graphs, the consensus follower law and
the leader law (Liang et al. 2022, section 4), unicycle conversion. Pure
numpy/scipy except :mod:`agv_ros.formation_node`."""
