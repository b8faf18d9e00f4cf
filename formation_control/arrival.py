"""The one definition of arrival, used by the leader's controller, the
demo's summary, the offline runner and every benchmark.

* The **leader** has arrived when it is within ``xy_goal_tolerance`` of the
  goal (the path ends at the goal the user named, so the end of the path and
  the goal are the same point) and, when the goal gives a yaw, within
  ``yaw_goal_tolerance`` of it (the leader turns to it at the goal, as
  Nav2's last step does: a leader creeping into the tolerance at the end of
  its path has not arrived before it has turned).
* The **formation** has arrived when the leader has, every follower is
  within the same tolerance of its slot (where the slot is at the end: see
  :meth:`formation_control.pathframe.PathFrame.desired`), and every AGV
  stands still (``|v| < STOP_V_MPS``, ``|omega| < STOP_OMEGA_RADPS``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["STOP_OMEGA_RADPS", "STOP_V_MPS", "desired_positions", "formation_arrived", "leader_arrived", "slot_errors"]

#: An AGV slower than these stands still.
STOP_V_MPS = 0.02
STOP_OMEGA_RADPS = 0.05


def leader_arrived(pose: ArrayLike, goal: ArrayLike, tolerance_m: float,
                   yaw_tolerance_rad: float | None = None) -> bool:
    """The leader at ``pose`` ``(x, y)`` or ``(x, y, yaw)`` is within
    ``tolerance_m`` of ``goal`` ``(x, y)`` or ``(x, y, yaw)`` and, when the
    goal gives a yaw and ``yaw_tolerance_rad`` is given, its yaw within
    ``yaw_tolerance_rad`` of the goal's.

    Raises
    ------
    ValueError
        If the yaw is to be checked and ``pose`` gives none.
    """
    p = np.asarray(pose, dtype=float).reshape(-1)
    g = np.asarray(goal, dtype=float).reshape(-1)
    d = p[:2] - g[:2]
    if not np.hypot(d[0], d[1]) <= tolerance_m:
        return False
    if yaw_tolerance_rad is None or g.size < 3:
        return True
    if p.size < 3:
        raise ValueError("the goal gives a yaw: the leader's pose must give one too")
    return bool(abs(math.remainder(float(p[2] - g[2]), 2.0 * math.pi)) <= yaw_tolerance_rad)


def slot_errors(positions: ArrayLike, desired: ArrayLike) -> np.ndarray:
    """Distance of every AGV from its desired position: positions (..., N, 2)
    or (..., N, 3) (a yaw column is ignored), desired (..., N, 2); returns
    (..., N), e.g. (N,) for one step or (T, N) for a run."""
    e = np.asarray(positions, dtype=float)[..., :2] - np.asarray(desired, dtype=float)
    return np.hypot(e[..., 0], e[..., 1])


def formation_arrived(positions: ArrayLike, velocities: ArrayLike, desired: ArrayLike, leader_index: int,
                      goal: ArrayLike, tolerance_m: float, yaw_tolerance_rad: float | None = None) -> bool:
    """The whole formation has arrived (see the module docstring).

    Parameters
    ----------
    positions : array_like, shape (N, 2) or (N, 3)
        Every AGV's position (and yaw: needed when the goal's yaw is checked).
    velocities : array_like, shape (N, 2)
        ``[v, omega]`` of every AGV.
    desired : array_like, shape (N, 2)
        Every AGV's slot position at the goal (the leader's row is ignored).
    leader_index : int
    goal : array_like, shape (2,) or (3,)
        The leader's goal ``(x, y)`` or ``(x, y, yaw)``.
    tolerance_m : float
        ``xy_goal_tolerance``.
    yaw_tolerance_rad : float, optional
        ``yaw_goal_tolerance``: the leader's yaw is checked against a goal's
        yaw (:func:`leader_arrived`); None: not checked.
    """
    pos = np.asarray(positions, dtype=float)
    vel = np.asarray(velocities, dtype=float)
    if not leader_arrived(pos[leader_index], goal, tolerance_m, yaw_tolerance_rad):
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
    :meth:`~formation_control.pathframe.PathFrame.rigid_now`). While the
    leader turns to a goal's yaw, the path frame's slots turned round the
    leader as far as it has turned
    (:meth:`~formation_control.pathframe.PathFrame.end_slots`).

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
    end = frame.end_angle(s_l, float(lp[2])) if mode == "path" and not rigid else 0.0
    if end:
        # the leader turns to the goal's yaw and the slots round it (PathFrame.end_slots),
        # moved by its offset from its own slot as below
        return frame.end_round(s_l, lp, end, sigma)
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
