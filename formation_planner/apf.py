"""Paper section 2: the improved artificial potential field (APF).

The fields (Eqs. 1-9) are pure, vectorised functions of world points in
metres. Obstacles are point sets: on a grid every occupied cell contributes
the **nearest point of its square** to the query point (not its centre), so a
free cell centre beside a wall is 0.5 cell from it, as a robot would be.

:func:`apf_plan` uses the field alone as a planner, on the grid: from its
cell the robot takes the allowed 8-connected move (no corner cutting) best
aligned with the resultant force (the discrete form of Eq. 10: the step
length ``l`` is one cell, ``l = resolution``). A local minimum is detected
with the reading of section 2.3 (net displacement over the last
``trap_window`` steps below ``trap_beta * l``); a dynamic virtual target
(Eq. 11) is then placed beside the "effective obstacle" and attracts the
robot until it reaches it or gets closer to the goal than where it was
trapped; then the virtual target is withdrawn. A goal cell among the
allowed neighbours is always taken. Loops are removed from the returned cell
path. The planner is deterministic.

Choices where the paper is silent (documented here and in msgs_doc):

* ``F_rep2`` points toward the goal and is set to 0 *at* the goal (its
  magnitude ``rho_g^(n-1)`` diverges there while its direction is
  undefined).
* While a virtual target is active it plays the goal's role in all of
  Eqs. 1-9 (attraction and the ``rho_g`` factor of the repulsion).
* Effective obstacle ``X_b``: among the obstacles within ``rho_0`` of the
  trapped robot, those on the side of the robot-goal line holding more of
  them; ``X_b`` is the one of them farthest from that line. When the robot
  is trapped again while a virtual target is active, the offsets grow
  (``beta_1, beta_2`` times the number of consecutive traps) and the side
  alternates. The target is clipped onto the map.
* Trap memory: after the first local minimum ("the obstacle information is
  stored", section 2.3) the robot counts its visits per cell and moves to
  the least visited allowed neighbour, the force direction breaking ties.
  Without this the discrete robot falls back into the same minimum as soon
  as a virtual target is withdrawn; with it the walk is a node-counting
  walk, which on a finite grid eventually reaches a reachable goal (it may
  still run out of ``max_steps`` or ``max_virtual_targets``). The plain APF (``virtual_targets=False``) has neither and
  fails at its first local minimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agv_common.errors import ErrorCode, ParameterError, PlanningError
from agv_common.grid import MOVES, GridMap
from formation_planner.cellplan import CellPlan

__all__ = [
    "ApfParams",
    "attractive_force",
    "classical_repulsive_force",
    "improved_repulsive_force",
    "resultant_force",
    "grid_obstacle_points",
    "force_field",
    "virtual_target",
    "apf_plan",
]

_RHO_FLOOR = 1e-6  # metres: distance floor so a point on an obstacle stays finite


@dataclass(frozen=True)
class ApfParams:
    """Parameters of the improved APF (paper section 2).

    Attributes
    ----------
    k_att : float
        Attractive gain ``k`` of Eq. 1, force per metre of distance (default 1.0).
    eta : float
        Improved repulsive gain ``eta`` of Eqs. 4-8 (default 2.0).
    k_rep : float
        Classical repulsive gain ``k_z`` of Eq. 2, used when ``improved`` is
        False (default 2.0).
    rho_0 : float
        Obstacle influence range ``rho_0`` in metres (default 2.0).
    n : float
        Regulation constant ``n`` of Eq. 4, in (0, 1) (default 0.5).
    improved : bool
        Use the improved repulsion (Eqs. 4-8) instead of Eq. 2 (default True).
    trap_window : int
        Number of steps over which the net displacement is measured for the
        local-minimum test (default 8).
    trap_beta : float
        ``beta`` of section 2.3, in [2, 4]: trapped when the net displacement
        over ``trap_window`` steps is below ``trap_beta * l`` (default 2.0).
    beta_1, beta_2 : float
        Virtual target offsets of Eq. 11 along x and y, metres (default 2.0).
    virtual_targets : bool
        Enable the dynamic virtual target (default True); False gives the
        plain APF that stops at the first local minimum.
    max_virtual_targets : int
        Virtual targets placed before giving up (default 30).
    max_steps : int
        Steps before giving up; 0 means ``4 * n_cells`` (default 0).
    """

    k_att: float = 1.0
    eta: float = 2.0
    k_rep: float = 2.0
    rho_0: float = 2.0
    n: float = 0.5
    improved: bool = True
    trap_window: int = 8
    trap_beta: float = 2.0
    beta_1: float = 2.0
    beta_2: float = 2.0
    virtual_targets: bool = True
    max_virtual_targets: int = 30
    max_steps: int = 0

    def __post_init__(self) -> None:
        for name in ("k_att", "eta", "k_rep", "rho_0", "beta_1", "beta_2"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0.0:
                raise ParameterError(f"ApfParams.{name} must be a finite number > 0, got {v!r}")
        if not 0.0 < float(self.n) < 1.0:
            raise ParameterError(f"ApfParams.n must lie in (0, 1), got {self.n!r}")
        if not 2.0 <= float(self.trap_beta) <= 4.0:
            raise ParameterError(f"ApfParams.trap_beta must lie in [2, 4], got {self.trap_beta!r}")
        if int(self.trap_window) <= float(self.trap_beta) * np.sqrt(2.0):
            raise ParameterError(
                f"ApfParams.trap_window must exceed trap_beta*sqrt(2) steps, got {self.trap_window!r}"
            )
        if int(self.max_virtual_targets) < 0 or int(self.max_steps) < 0:
            raise ParameterError("ApfParams.max_virtual_targets and max_steps must be >= 0")


# ----------------------------------------------------------------- fields
def _as_points(points) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    return p.reshape(-1, 2)


def attractive_force(points, goal, k_att: float = 1.0) -> np.ndarray:
    """Eq. 1: ``F_att = -grad(0.5 k |X - X_g|^2) = k (X_g - X)``.

    Parameters
    ----------
    points : array_like, shape (k, 2) or (2,)
        World points in metres.
    goal : array_like, shape (2,)
        Goal (or virtual target) in metres.
    k_att : float
        Attractive gain.

    Returns
    -------
    numpy.ndarray, shape (k, 2)
    """
    p = _as_points(points)
    return float(k_att) * (np.asarray(goal, dtype=float).reshape(1, 2) - p)  # Eq. 1


def _pairs(points, obstacles, rho_0):
    p = _as_points(points)
    o = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    diff = p[:, None, :] - o[None, :, :]  # (k, m, 2) obstacle -> point
    rho = np.maximum(np.hypot(diff[..., 0], diff[..., 1]), _RHO_FLOOR)
    inside = rho <= rho_0
    unit = diff / rho[..., None]
    return p, rho, inside, unit


def classical_repulsive_force(points, obstacles, k_rep: float, rho_0: float) -> np.ndarray:
    """Eq. 2 (baseline): ``k_z (1/rho - 1/rho_0) / rho^2`` away from each
    obstacle point within ``rho_0``, summed over obstacles.

    Parameters
    ----------
    points : array_like, shape (k, 2)
    obstacles : array_like, shape (m, 2)
        Obstacle points (metres).
    k_rep, rho_0 : float
        Gain and influence range (metres).

    Returns
    -------
    numpy.ndarray, shape (k, 2)
    """
    _, rho, inside, unit = _pairs(points, obstacles, rho_0)
    mag = np.where(inside, k_rep * (1.0 / rho - 1.0 / rho_0) / rho**2, 0.0)  # Eq. 2
    return np.sum(mag[..., None] * unit, axis=1)


def improved_repulsive_force(points, obstacles, goal, eta: float, rho_0: float,
                             n: float) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. 4-8: the two parts of the improved repulsion, summed over obstacles.

    ``F_rep1 = eta (1/rho - 1/rho_0) rho_g^n / rho^2`` away from the obstacle;
    ``F_rep2 = (n/2) eta (1/rho - 1/rho_0)^2 rho_g^(n-1)`` toward the goal
    (0 at the goal itself).

    Returns
    -------
    (F_rep1, F_rep2) : tuple of numpy.ndarray, each shape (k, 2)
    """
    p, rho, inside, unit = _pairs(points, obstacles, rho_0)
    to_goal = np.asarray(goal, dtype=float).reshape(1, 2) - p
    rho_g = np.hypot(to_goal[:, 0], to_goal[:, 1])
    at_goal = rho_g <= 1e-12
    safe_g = np.where(at_goal, 1.0, rho_g)
    g_unit = np.where(at_goal[:, None], 0.0, to_goal / safe_g[:, None])
    w = np.where(inside, 1.0 / rho - 1.0 / rho_0, 0.0)
    mag1 = eta * w * (rho_g**n)[:, None] / rho**2  # Eqs. 5-6
    f1 = np.sum(mag1[..., None] * unit, axis=1)
    mag2 = 0.5 * n * eta * np.sum(w**2, axis=1) * np.where(at_goal, 0.0, safe_g ** (n - 1.0))  # Eqs. 7-8
    f2 = mag2[:, None] * g_unit
    return f1, f2


def resultant_force(points, obstacles, goal, params: ApfParams) -> np.ndarray:
    """Eq. 9: attraction plus the repulsion of every obstacle within ``rho_0``
    (improved Eqs. 4-8, or classical Eq. 2 when ``params.improved`` is False).

    Returns
    -------
    numpy.ndarray, shape (k, 2)
    """
    f = attractive_force(points, goal, params.k_att)
    if np.asarray(obstacles).size == 0:
        return f
    if params.improved:
        f1, f2 = improved_repulsive_force(points, obstacles, goal, params.eta, params.rho_0, params.n)
        return f + f1 + f2  # Eq. 9
    return f + classical_repulsive_force(points, obstacles, params.k_rep, params.rho_0)


# -------------------------------------------------------------- on a grid
def grid_obstacle_points(grid: GridMap, point, rho_0: float) -> np.ndarray:
    """Nearest points (metres), shape (m, 2), of the occupied cells' squares
    lying within ``rho_0`` of the world ``point``."""
    x, y = (float(v) for v in np.asarray(point, dtype=float).ravel()[:2])
    res = grid.resolution
    r = int(np.ceil(rho_0 / res)) + 1
    ix, iy = grid.world_to_cell(x, y)
    x0, x1 = max(ix - r, 0), min(ix + r + 1, grid.width)
    y0, y1 = max(iy - r, 0), min(iy + r + 1, grid.height)
    if x0 >= x1 or y0 >= y1:
        return np.zeros((0, 2))
    oy, ox = np.nonzero(grid.occupied[y0:y1, x0:x1])
    if ox.size == 0:
        return np.zeros((0, 2))
    lo_x = grid.origin[0] + (ox + x0) * res
    lo_y = grid.origin[1] + (oy + y0) * res
    q = np.column_stack([np.clip(x, lo_x, lo_x + res), np.clip(y, lo_y, lo_y + res)])
    d = np.hypot(q[:, 0] - x, q[:, 1] - y)
    return q[d <= rho_0]


def force_field(grid: GridMap, goal, params: ApfParams | None = None) -> np.ndarray:
    """Resultant force (Eq. 9) at every cell centre, shape (n_cells, 2).

    Occupied cells get 0. ``goal`` is a world point in metres. Vectorised
    over cells: one pass per obstacle offset within ``rho_0``.
    """
    params = params or ApfParams()
    h, w = grid.height, grid.width
    res = grid.resolution
    iy, ix = np.mgrid[0:h, 0:w]
    cx = grid.origin[0] + (ix.ravel() + 0.5) * res
    cy = grid.origin[1] + (iy.ravel() + 0.5) * res
    pts = np.column_stack([cx, cy])
    g = np.asarray(goal, dtype=float).reshape(2)
    force = attractive_force(pts, g, params.k_att)
    to_goal = g[None, :] - pts
    rho_g = np.hypot(to_goal[:, 0], to_goal[:, 1])
    at_goal = rho_g <= 1e-12
    safe_g = np.where(at_goal, 1.0, rho_g)
    g_unit = np.where(at_goal[:, None], 0.0, to_goal / safe_g[:, None])
    r = int(np.ceil(params.rho_0 / res)) + 1
    occ = np.pad(grid.occupied, r, constant_values=False)
    rep = np.zeros_like(force)
    w2 = np.zeros(pts.shape[0])
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dx == 0 and dy == 0:
                continue
            has = occ[r + dy : r + dy + h, r + dx : r + dx + w].ravel()
            if not has.any():
                continue
            # nearest point of the obstacle square at offset (dx, dy) to the centre
            qx = cx + (dx - 0.5 * np.sign(dx)) * res
            qy = cy + (dy - 0.5 * np.sign(dy)) * res
            diff = pts - np.column_stack([qx, qy])
            rho = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), _RHO_FLOOR)
            use = has & (rho <= params.rho_0)
            if not use.any():
                continue
            unit = diff / rho[:, None]
            if params.improved:
                wgt = np.where(use, 1.0 / rho - 1.0 / params.rho_0, 0.0)
                rep += (params.eta * wgt * rho_g**params.n / rho**2)[:, None] * unit  # Eqs. 5-6
                w2 += wgt**2
            else:
                mag = np.where(use, params.k_rep * (1.0 / rho - 1.0 / params.rho_0) / rho**2, 0.0)
                rep += mag[:, None] * unit  # Eq. 2
    if params.improved:
        mag2 = 0.5 * params.n * params.eta * w2 * np.where(at_goal, 0.0, safe_g ** (params.n - 1.0))
        rep += mag2[:, None] * g_unit  # Eqs. 7-8
    out = force + rep  # Eq. 9
    out[grid.occupied.ravel()] = 0.0
    return out


def virtual_target(robot, goal, obstacles, params: ApfParams, attempt: int = 1) -> np.ndarray:
    """Eq. 11: the dynamic virtual sub-target for a trapped robot.

    ``x_t = x_b + a*beta_1*sign(x_g - x)``, ``y_t = y_b + a*beta_2*sign(y_g - y)``
    with ``a = attempt`` (the number of consecutive traps) and ``X_b`` the
    effective obstacle (see the module docstring); on even attempts the
    less crowded side is used. With no obstacle nearby ``X_b`` is the robot.

    Returns
    -------
    numpy.ndarray, shape (2,)
    """
    p = np.asarray(robot, dtype=float).reshape(2)
    g = np.asarray(goal, dtype=float).reshape(2)
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    xb = p
    if obs.shape[0]:
        d = g - p
        dn = np.hypot(*d)
        u = d / dn if dn > 0 else np.array([1.0, 0.0])
        rel = obs - p
        cross = u[0] * rel[:, 1] - u[1] * rel[:, 0]  # signed distance from the robot-goal line
        left = cross > 0
        side = left if left.sum() >= (~left).sum() else ~left
        if attempt % 2 == 0 and (~side).any():
            side = ~side
        cand = np.nonzero(side)[0]
        xb = obs[cand[np.argmax(np.abs(cross[cand]))]]
    a = float(attempt)
    return np.array([xb[0] + a * params.beta_1 * np.sign(g[0] - p[0]),  # Eq. 11
                     xb[1] + a * params.beta_2 * np.sign(g[1] - p[1])])


def _remove_loops(cells: list[int]) -> np.ndarray:
    out: list[int] = []
    pos: dict[int, int] = {}
    for c in cells:
        if c in pos:
            k = pos[c]
            for d in out[k + 1 :]:
                del pos[d]
            del out[k + 1 :]
        else:
            pos[c] = len(out)
            out.append(c)
    return np.asarray(out, dtype=np.int64)


def apf_plan(grid: GridMap, start: int, goal: int, *, params: ApfParams | None = None,
             rng: np.random.Generator | None = None) -> CellPlan:
    """Plan with the improved APF alone (deterministic; ``rng`` is unused).

    Parameters
    ----------
    grid : GridMap
    start, goal : int
        Flat indices of free cells.
    params : ApfParams, optional

    Returns
    -------
    CellPlan
        ``iterations`` holds the number of steps taken, ``best_iteration``
        the number of virtual targets placed.

    Raises
    ------
    PlanningError
        NO_VALID_PATH when the robot is trapped (virtual targets disabled or
        exhausted), has no allowed move, or exceeds ``max_steps``.
    """
    params = params or ApfParams()
    table = grid.neighbour_table
    res = grid.resolution
    unit_moves = MOVES / np.hypot(MOVES[:, 0], MOVES[:, 1])[:, None]
    goal_xy = grid.cells_to_world([goal])[0]
    max_steps = params.max_steps or 4 * grid.n_cells
    cur = int(start)
    cells = [cur]
    visited = {cur: 1}
    pos_hist = [grid.cells_to_world([cur])[0]]
    target = goal_xy
    vt_active = False
    attempts = 0
    n_vt = 0
    trap_dist = np.inf
    last_trap_step = -10**9
    lo = np.array(grid.origin) + 0.5 * res
    hi = lo + np.array([grid.width - 1, grid.height - 1]) * res
    for step in range(max_steps):
        if cur == goal:
            return CellPlan(cells=_remove_loops(cells), iterations=step, best_iteration=n_vt,
                            history=[])
        p = pos_hist[-1]
        if vt_active and (np.hypot(*(p - target)) <= res
                          or np.hypot(*(p - goal_xy)) < trap_dist - res):
            vt_active = False  # withdraw the virtual target
            target = goal_xy
        obs = grid_obstacle_points(grid, p, params.rho_0)
        f = resultant_force(p, obs, target, params)[0]
        nbr = table[cur]
        ok = nbr >= 0
        if not ok.any():
            raise PlanningError(ErrorCode.NO_VALID_PATH, f"APF: start cell {cur} has no allowed move")
        if goal in nbr[ok]:
            nxt = int(goal)
        else:
            score = np.where(ok, unit_moves @ f, -np.inf)  # discrete Eq. 10
            if n_vt:
                # after a first trap (section 2.3: "the obstacle information is
                # stored") the robot moves to its least visited allowed
                # neighbour, ties broken by the force direction
                count = np.array([visited.get(int(c), 0) for c in nbr], dtype=float)
                score = np.where(ok, score - 1e9 * count, score)
            nxt = int(nbr[int(np.argmax(score))])
        cur = nxt
        visited[cur] = visited.get(cur, 0) + 1
        cells.append(cur)
        pos_hist.append(grid.cells_to_world([cur])[0])
        w = params.trap_window
        if (len(pos_hist) > w and step - last_trap_step >= w
                and np.hypot(*(pos_hist[-1] - pos_hist[-1 - w])) < params.trap_beta * res):
            # section 2.3: local minimum
            here = pos_hist[-1]
            if not params.virtual_targets:
                raise PlanningError(
                    ErrorCode.NO_VALID_PATH,
                    f"APF trapped in a local minimum at ({here[0]:g}, {here[1]:g}) "
                    "(virtual targets disabled)")
            if n_vt >= params.max_virtual_targets:
                raise PlanningError(
                    ErrorCode.NO_VALID_PATH,
                    f"APF still trapped at ({here[0]:g}, {here[1]:g}) after "
                    f"{n_vt} virtual targets")
            attempts = attempts + 1 if vt_active else 1
            trap_dist = min(trap_dist, float(np.hypot(*(here - goal_xy)))) if vt_active else float(
                np.hypot(*(here - goal_xy)))
            near = grid_obstacle_points(grid, here, params.rho_0)
            target = np.clip(virtual_target(here, goal_xy, near, params, attempts), lo, hi)
            vt_active = True
            n_vt += 1
            last_trap_step = step
    raise PlanningError(ErrorCode.NO_VALID_PATH,
                        f"APF did not reach the goal within max_steps = {max_steps}")
