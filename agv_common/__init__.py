"""The bottom layer: what every other package of the project shares.

* :mod:`agv_common.errors` typed errors (all ``ValueError``) and Nav2's
  ComputePathToPose error codes;
* :mod:`agv_common.angles` angle wrapping and yaw quaternions;
* :mod:`agv_common.limits` the AGV's velocity/acceleration limits and the
  one function that applies them (:func:`~agv_common.limits.apply_limits`),
  used by the simulator and by the unicycle conversion alike;
* :mod:`agv_common.grid` the occupancy grid every planner and the simulator
  work on;
* :mod:`agv_common.schema` declarative parameter rows (name, type, default,
  range, units, doc) shared by the nodes, the fleet loader and msgs_doc.

numpy and scipy only; nothing here imports another package of the project.
"""
