"""The one definition of arrival, used by the leader's controller, the
demo's summary, the offline runner and every benchmark.

* The **leader** has arrived when it is within ``xy_goal_tolerance`` of the
  goal (the path ends at the goal the user named, so the end of the path and
  the goal are the same point).
* The **formation** has arrived when the leader has, every follower is
  within the same tolerance of its slot (where the slot is at the end: see
  :meth:`formation_control.pathframe.PathFrame.desired`), and every AGV
  stands still (``|v| < STOP_V_MPS``, ``|omega| < STOP_OMEGA_RADPS``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["STOP_OMEGA_RADPS", "STOP_V_MPS", "desired_positions", "formation_arrived", "leader_arrived", "slot_errors"]

#: An AGV slower than these stands still.
STOP_V_MPS = 0.02
STOP_OMEGA_RADPS = 0.05


def leader_arrived(xy: ArrayLike, goal_xy: ArrayLike, tolerance_m: float) -> bool:
    """The leader at ``xy`` is within ``tolerance_m`` of ``goal_xy``."""
    d = np.asarray(xy, dtype=float)[:2] - np.asarray(goal_xy, dtype=float)[:2]
    return bool(np.hypot(d[0], d[1]) <= tolerance_m)


def slot_errors(positions: ArrayLike, desired: ArrayLike) -> np.ndarray:
    """Distance of every AGV from its desired position: positions (..., N, 2)
    or (..., N, 3) (a yaw column is ignored), desired (..., N, 2); returns
    (..., N), e.g. (N,) for one step or (T, N) for a run."""
    e = np.asarray(positions, dtype=float)[..., :2] - np.asarray(desired, dtype=float)
    return np.hypot(e[..., 0], e[..., 1])


def formation_arrived(positions: ArrayLike, velocities: ArrayLike, desired: ArrayLike, leader_index: int,
                      goal_xy: ArrayLike, tolerance_m: float) -> bool:
    """The whole formation has arrived (see the module docstring).

    Parameters
    ----------
    positions : array_like, shape (N, 2) or (N, 3)
        Every AGV's position (a yaw column is ignored).
    velocities : array_like, shape (N, 2)
        ``[v, omega]`` of every AGV.
    desired : array_like, shape (N, 2)
        Every AGV's slot position at the goal (the leader's row is ignored).
    leader_index : int
    goal_xy : array_like, shape (2,)
    tolerance_m : float
        ``xy_goal_tolerance``.
    """
    pos = np.asarray(positions, dtype=float)
    vel = np.asarray(velocities, dtype=float)
    if not leader_arrived(pos[leader_index], goal_xy, tolerance_m):
        return False
    err = slot_errors(pos, desired)
    err[leader_index] = 0.0
    still = bool(np.all(np.abs(vel[:, 0]) < STOP_V_MPS) and np.all(np.abs(vel[:, 1]) < STOP_OMEGA_RADPS))
    return bool(np.all(err <= tolerance_m)) and still


def desired_positions(frame, shape, leader_pose: ArrayLike, mode: str = "path") -> np.ndarray:
    """Every AGV's slot position (N, 2) for the leader's actual pose, as the
    followers aim at it: on the path frame (``mode="path"``; the leader's arc
    length is its projection on the path, and every slot moves by the
    leader's offset from its own slot there, so the leader's row is its
    position) or turned rigidly with the
    leader's yaw (``mode="leader"``, the paper's Eq. 27 slots, and while the
    formation turns round the leader at the start,
    :meth:`~formation_control.pathframe.PathFrame.rigid_now`).

    Parameters
    ----------
    frame : formation_control.pathframe.PathFrame
        The path frame (its shape is used for ``mode="leader"`` too).
    shape : formation_control.shape.FormationShape
    leader_pose : array_like, shape (3,)
    mode : {"path", "leader"}
    """
    lp = np.asarray(leader_pose, dtype=float)
    s_l = frame.project(lp[:2])
    sigma = frame.sigma(s_l)
    rigid = frame.rigid_now(s_l, float(lp[2]))
    if mode == "path" and not rigid:
        # the slots round where the leader is: its offset from its own slot on
        # the path (a corner's rounding, its tracking error) moves them all, as
        # the consensus law moves the followers (Eq. 27: e_i -> e_leader), each
        # as far as keeps clear of the shelves (PathFrame.shifted)
        return frame.desired_round(s_l, lp, shape.leader_index, sigma)
    if rigid:
        sigma = frame.rotate_sigma
    c, s = np.cos(lp[2]), np.sin(lp[2])
    return lp[:2] + shape.slots_at(sigma) @ np.array([[c, -s], [s, c]]).T
