"""Paper section 3: classical and improved ant colony optimisation (ACO).

Ants walk the 8-connected grid (no corner cutting, moves from
:attr:`GridMap.neighbour_table`). Pheromone lives on directed edges, an array
``tau`` of shape (n_cells, 8) aligned with the neighbour table. All ``M`` ants
of an iteration move together as numpy arrays: one ``rng.random(M)`` draw per
step, a per-ant tabu mask (M, n_cells), and **backtracking**: an ant with no
allowed move pops its own stack (the dead-end cell stays tabu), so no ant dies
in a dead end; an ant fails only when its stack empties (the goal is
unreachable) or it exceeds ``max_steps``. Because visited cells stay tabu a
path never repeats a cell (it is loop-free by construction).

Variants (:func:`run` ``name``):

``"aco"``
    The paper's classical baseline read literally: Eq. 13 ``eta_ij = 1/d_ij``
    (1 or 1/sqrt(2), no goal direction), uniform initial pheromone, global
    update Eqs. 14-15 by every ant that reached the goal.
``"aco-goal"``
    Classical with the common goal heuristic ``eta_j = 1/|X_j - X_g|``
    (Euclidean, in cells; 1/0.1 at the goal itself).
``"apf-aco"``
    The paper's improved algorithm: Eq. 19 transition
    ``tau^alpha eta^beta eta_F^gamma`` where

    * ``eta_ij = 1/(d_ij + h_j)`` with ``h_j`` the octile distance from ``j`` to
      the goal (obstacle-free, purely geometric; an A*-style "cost so far plus
      estimate" of the move): our choice, the paper does not give the eta of
      Eq. 19 beyond Eq. 13's ``1/d_ij``, which carries no goal direction;
    * ``eta_F = max((1 + cos theta)/2, eta_f_floor)`` with ``theta`` the angle
      between move ``i -> j`` and the improved-APF resultant force at cell
      ``i`` (:func:`formation_planner.apf.force_field`);

    initial pheromone ``tau_init`` raised by ``seed_boost`` on edges entering
    cells within ``seed_radius`` cells (Chebyshev) of the
    :func:`formation_planner.apf.apf_plan` path (uniform if APF fails); Eq. 16
    local update on every crossed edge; Eq. 17 global update read as: every
    edge evaporates ``tau <- (1 - rho) tau``, then the edges of the
    iteration's best path gain ``epsilon * L_worst / L_best`` (worst and best
    over that iteration's successful ants); ``tau`` clipped to
    ``[tau_min, tau_max]``; Eq. 18 adaptive volatility. When ``improve`` is
    on, the iteration's best few paths are shortened geometrically before
    the update (see :func:`shorten_path`: cut to a later path cell that is an
    allowed neighbour; replace a sub-path by a free octile run when
    shorter). This looks only at the path's own cells and straight runs
    between them; no search over the map is made.
``"geodesic-aco"``
    apf-aco with ``h_j`` the exact geodesic distance to the goal
    (:func:`formation_planner.exact.distance_field`): an improvement beyond
    the paper, separately named because it needs a full Dijkstra pass.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from agv_common.errors import ErrorCode, ParameterError, PlanningError
from agv_common.grid import MOVE_COST, MOVES, GridMap
from formation_planner.apf import ApfParams, apf_plan, force_field
from formation_planner.planning import CellPlan

__all__ = [
    "AcoParams",
    "VARIANTS",
    "heuristic_table",
    "initial_pheromone",
    "local_update",
    "global_update_classical",
    "global_update_improved",
    "adapt_volatility",
    "shorten_path",
    "run",
]

VARIANTS = ("aco", "aco-goal", "apf-aco", "geodesic-aco")
_UNIT_MOVES = MOVES / np.hypot(MOVES[:, 0], MOVES[:, 1])[:, None]


@dataclass(frozen=True)
class AcoParams:
    """ACO parameters; the first six are the paper's Table 2.

    Attributes
    ----------
    n_ants : int
        Ants per iteration ``M`` (default 30).
    n_iterations : int
        Iterations ``N_max`` (default 50).
    alpha : float
        Pheromone exponent (default 1).
    beta : float
        Heuristic exponent of ``eta_ij`` (default 6).
    rho : float
        Global evaporation ``rho`` in (0, 1) (default 0.1); the starting value
        for Eq. 18.
    q : float
        Pheromone intensity ``Q`` of Eq. 15 (default 10).
    gamma : float
        Exponent of the APF heuristic ``eta_F`` in Eq. 19 (default 2).
    eta_f_floor : float
        Lower bound of ``eta_F`` in (0, 1] so that moves against the force
        stay possible (default 0.05).
    tau_init : float
        Uniform initial pheromone (default 1).
    seed_boost : float
        Factor >= 1 on the initial pheromone of edges near the APF path
        (default 2; 1 disables seeding).
    seed_radius : int
        Chebyshev radius in cells of "near the APF path" (default 1).
    local_lambda : float
        ``lambda`` of Eq. 16 in (0, 1) (default 0.1).
    tau_0 : float
        ``tau_0`` of Eq. 16, the small value crossed edges relax to
        (default 0.1).
    tau_min, tau_max : float
        Pheromone bounds of the improved variants (default 0.05 and 20).
    epsilon : float
        ``epsilon`` of Eq. 17 in (0, 1] (default 0.5).
    stagnation_T : int
        ``T`` of Eq. 18: iterations without a better path before ``rho``
        decays (default 5).
    gamma_rho : float
        Decay factor of Eq. 18 in (0, 1) (default 0.9).
    rho_min : float
        Floor of ``rho`` in Eq. 18, in (0, rho] (default 0.05).
    improve : bool
        Geometric shortening of the best ``improve_top`` paths of each
        iteration in the improved variants (default True).
    improve_top : int
        How many of an iteration's shortest ant paths are shortened (default 3).
    max_steps : int
        Step cap per ant per iteration (moves plus backtracks); 0 means
        ``4 * free cells`` (default 0).
    stop_after : int
        Optional convergence stop: end after this many iterations without a
        better path; 0 (default) runs all ``n_iterations``.
    apf : ApfParams
        Field parameters for ``eta_F`` and the seeding path.
    """

    n_ants: int = 30
    n_iterations: int = 50
    alpha: float = 1.0
    beta: float = 6.0
    rho: float = 0.1
    q: float = 10.0
    gamma: float = 2.0
    eta_f_floor: float = 0.05
    tau_init: float = 1.0
    seed_boost: float = 2.0
    seed_radius: int = 1
    local_lambda: float = 0.1
    tau_0: float = 0.1
    tau_min: float = 0.05
    tau_max: float = 20.0
    epsilon: float = 0.5
    stagnation_T: int = 5
    gamma_rho: float = 0.9
    rho_min: float = 0.05
    improve: bool = True
    improve_top: int = 3
    max_steps: int = 0
    stop_after: int = 0
    apf: ApfParams = field(default_factory=ApfParams)

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ParameterError:
            return ParameterError(f"AcoParams.{name} {why}, got {getattr(self, name)!r}")

        for name in ("n_ants", "n_iterations"):
            if int(getattr(self, name)) < 1:
                raise bad(name, "must be an integer >= 1")
        for name in ("alpha", "beta", "gamma"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise bad(name, "must be a finite number >= 0")
        for name in ("rho", "local_lambda", "gamma_rho"):
            if not 0.0 < float(getattr(self, name)) < 1.0:
                raise bad(name, "must lie in (0, 1)")
        for name in ("q", "tau_init", "tau_0", "tau_min", "tau_max"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise bad(name, "must be a finite number > 0")
        if not 0.0 < float(self.eta_f_floor) <= 1.0:
            raise bad("eta_f_floor", "must lie in (0, 1]")
        if not 0.0 < float(self.epsilon) <= 1.0:
            raise bad("epsilon", "must lie in (0, 1]")
        if not 0.0 < float(self.rho_min) <= float(self.rho):
            raise bad("rho_min", "must lie in (0, rho]")
        if float(self.tau_min) > float(self.tau_max):
            raise bad("tau_min", "must not exceed tau_max")
        if float(self.seed_boost) < 1.0:
            raise bad("seed_boost", "must be >= 1")
        for name in ("seed_radius", "stagnation_T", "max_steps", "stop_after", "improve_top"):
            if int(getattr(self, name)) < 0:
                raise bad(name, "must be an integer >= 0")
        if not isinstance(self.apf, ApfParams):
            raise bad("apf", "must be an ApfParams")


# ------------------------------------------------------------- heuristics
def _octile(grid: GridMap, goal: int) -> np.ndarray:
    ix, iy = grid.unravel(np.arange(grid.n_cells))
    gx, gy = grid.unravel(goal)
    dx, dy = np.abs(ix - gx), np.abs(iy - gy)
    return np.maximum(dx, dy) + (np.sqrt(2.0) - 1.0) * np.minimum(dx, dy)


def heuristic_table(name: str, grid: GridMap, goal: int, params: AcoParams) -> np.ndarray:
    """The heuristic factor ``eta^beta`` (times ``eta_F^gamma`` for the improved
    variants) of every directed edge, shape (n_cells, 8); 0 on forbidden moves.

    Raises
    ------
    PlanningError
        INVALID_PLANNER for an unknown ``name``.
    """
    table = grid.neighbour_table
    valid = table >= 0
    tgt = np.where(valid, table, 0)
    d = np.broadcast_to(MOVE_COST, table.shape)
    if name == "aco":
        eta = 1.0 / d  # Eq. 13 read literally
        h = np.where(valid, eta**params.beta, 0.0)
        return h
    if name == "aco-goal":
        ix, iy = grid.unravel(np.arange(grid.n_cells))
        gx, gy = grid.unravel(goal)
        dist = np.maximum(np.hypot(ix - gx, iy - gy), 0.1)
        eta = 1.0 / dist[tgt]
        return np.where(valid, eta**params.beta, 0.0)
    if name in ("apf-aco", "geodesic-aco"):
        if name == "apf-aco":
            hj = _octile(grid, goal)
        else:
            from formation_planner.exact import distance_field

            hj = np.asarray(distance_field(grid, goal), dtype=float)
        with np.errstate(divide="ignore"):
            eta = 1.0 / (d + hj[tgt])  # eta_ij of Eq. 19 (our choice, module doc)
        eta = np.where(np.isfinite(eta), eta, 0.0)
        f = force_field(grid, grid.cells_to_world([goal])[0], params.apf)
        norm = np.hypot(f[:, 0], f[:, 1])
        u = np.divide(f, norm[:, None], out=np.zeros_like(f), where=norm[:, None] > 0)
        cos = u @ _UNIT_MOVES.T  # (n_cells, 8)
        eta_f = np.maximum(0.5 * (1.0 + cos), params.eta_f_floor)  # APF heuristic of Eq. 19
        eta_f[norm == 0] = 1.0
        return np.where(valid, eta**params.beta * eta_f**params.gamma, 0.0)
    raise PlanningError(ErrorCode.INVALID_PLANNER,
                        f"unknown ACO variant {name!r}; choose one of {', '.join(VARIANTS)}")


def initial_pheromone(grid: GridMap, start: int, goal: int, params: AcoParams,
                      seeded: bool) -> np.ndarray:
    """Initial pheromone, shape (n_cells, 8): ``tau_init`` everywhere, times
    ``seed_boost`` on edges entering cells within ``seed_radius`` of the
    improved-APF path when ``seeded`` (and APF succeeds)."""
    table = grid.neighbour_table
    tau = np.full(table.shape, float(params.tau_init))
    if not seeded or params.seed_boost == 1.0:
        return tau
    try:
        cells = apf_plan(grid, start, goal, params=params.apf).cells
    except PlanningError:
        return tau  # APF failed: uniform
    near = np.zeros(grid.n_cells, dtype=bool)
    near[cells] = True
    if params.seed_radius > 0:
        r = int(params.seed_radius)
        near = ndimage.binary_dilation(near.reshape(grid.height, grid.width),
                                       structure=np.ones((2 * r + 1, 2 * r + 1), bool)).ravel()
    boost = (table >= 0) & near[np.where(table >= 0, table, 0)]
    tau[boost] *= params.seed_boost
    return tau


# ------------------------------------------------------ pheromone updates
def local_update(tau: np.ndarray, cells: np.ndarray, moves: np.ndarray, lam: float,
                 tau_0: float) -> None:
    """Eq. 16 in place on the crossed edges ``(cells[k], moves[k])``:
    ``tau <- (1 - lambda) tau + lambda tau_0``."""
    tau[cells, moves] = (1.0 - lam) * tau[cells, moves] + lam * tau_0  # Eq. 16


def _edges(grid: GridMap, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(from-cell, move column) of every step of a cell path."""
    path = np.asarray(path, dtype=np.int64)
    frm = path[:-1]
    k = np.argmax(grid.neighbour_table[frm] == path[1:, None], axis=1)
    return frm, k


def global_update_classical(tau: np.ndarray, grid: GridMap, paths: list[np.ndarray],
                            lengths, rho: float, q: float) -> None:
    """Eqs. 14-15 in place: evaporate every edge by ``(1 - rho)``, then each
    path ``k`` adds ``Q / L_k`` to each of its edges."""
    tau *= 1.0 - rho  # Eq. 14
    for p, length in zip(paths, lengths, strict=True):
        if len(p) > 1:
            frm, k = _edges(grid, p)
            np.add.at(tau, (frm, k), q / float(length))  # Eq. 15


def global_update_improved(tau: np.ndarray, grid: GridMap, best_path: np.ndarray,
                           l_best: float, l_worst: float, rho: float, epsilon: float,
                           tau_min: float, tau_max: float) -> None:
    """Eq. 17 in place (reading in the module doc): evaporate every edge, add
    ``epsilon * L_worst / L_best`` on the best path's edges, clip to
    ``[tau_min, tau_max]``."""
    tau *= 1.0 - rho
    if len(best_path) > 1:
        frm, k = _edges(grid, best_path)
        tau[frm, k] += epsilon * float(l_worst) / float(l_best)  # Eq. 17
    np.clip(tau, tau_min, tau_max, out=tau)


def adapt_volatility(rho: float, stall: int, params: AcoParams) -> float:
    """Eq. 18: after ``stagnation_T`` iterations without a better path,
    ``rho <- gamma_rho * rho`` while ``rho >= rho_min``, else ``rho_min``."""
    if params.stagnation_T == 0 or stall < params.stagnation_T:
        return rho
    return max(params.gamma_rho * rho, params.rho_min) if rho >= params.rho_min else params.rho_min


# ------------------------------------------------- geometric shortening
_MOVE_INDEX = np.full((3, 3), -1, dtype=np.int64)
for _k, (_dx, _dy) in enumerate(MOVES):
    _MOVE_INDEX[_dx + 1, _dy + 1] = _k
_RAYS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SHORTEN_MAX_CELLS = 4000  # longer paths skip the octile step (its arrays are n^2)


def ray_table(grid: GridMap) -> np.ndarray:
    """Number of consecutive allowed moves from each cell in each of the 8
    directions, shape (n_cells, 8) (cached per grid)."""
    rays = _RAYS.get(grid)
    if rays is not None:
        return rays
    table = grid.neighbour_table
    valid = table >= 0
    tgt = np.where(valid, table, 0)
    cols = np.arange(8)[None, :]
    rays = np.zeros(table.shape, dtype=np.int64)
    for _ in range(max(grid.width, grid.height) + 1):
        nxt = np.where(valid, 1 + rays[tgt, cols], 0)
        if np.array_equal(nxt, rays):
            break
        rays = nxt
    rays.setflags(write=False)
    _RAYS[grid] = rays
    return rays


def _run_cells(grid: GridMap, a: int, b: int, diagonal_first: bool) -> np.ndarray:
    """Cells after ``a`` of the octile run a -> b (assumed free)."""
    w = grid.width
    ax, ay, bx, by = a % w, a // w, b % w, b // w
    dx, dy = bx - ax, by - ay
    sx, sy = int(np.sign(dx)), int(np.sign(dy))
    nd = min(abs(dx), abs(dy))
    ns = max(abs(dx), abs(dy)) - nd
    st = sy * w + sx
    ss = sx if abs(dx) > abs(dy) else sy * w
    if diagonal_first:
        steps = [st] * nd + [ss] * ns
    else:
        steps = [ss] * ns + [st] * nd
    return a + np.cumsum(np.asarray(steps, dtype=np.int64))


def shorten_path(grid: GridMap, path) -> np.ndarray:
    """Shorten a cell path using only its own cells and straight runs.

    1. Cut: from each cell jump to the farthest later path cell that is an
       allowed neighbour (removes detours and loops).
    2. Octile runs: from each anchor, replace the sub-path to the farthest
       later path cell whose obstacle-free octile run (diagonal-first or
       straight-first, no corner cutting) is shorter than the sub-path.
       Freeness is read in O(1) from :func:`ray_table`, for all pairs of
       path cells at once.

    Returns a valid path, never longer than the input.
    """
    p = np.asarray(path, dtype=np.int64)
    if p.size < 3:
        return p
    table = grid.neighbour_table
    # 1. neighbour cuts
    pos = {int(c): i for i, c in enumerate(p)}
    out = [int(p[0])]
    i = 0
    while i < p.size - 1:
        j = max([pos.get(c, -1) for c in table[p[i]].tolist()] + [i + 1])
        out.append(int(p[j]))
        i = j
    p = np.asarray(out, dtype=np.int64)
    n = p.size
    if n < 3 or n > _SHORTEN_MAX_CELLS:
        return p
    # 2. octile runs, all pairs (a, b) of path positions
    w = grid.width
    rays = ray_table(grid)
    ix, iy = p % w, p // w
    step = np.where((np.abs(np.diff(ix)) == 1) & (np.abs(np.diff(iy)) == 1), np.sqrt(2.0), 1.0)
    cum = np.concatenate([[0.0], np.cumsum(step)])
    dx = ix[None, :] - ix[:, None]
    dy = iy[None, :] - iy[:, None]
    adx, ady = np.abs(dx), np.abs(dy)
    sx, sy = np.sign(dx), np.sign(dy)
    nd = np.minimum(adx, ady)
    ns = np.maximum(adx, ady) - nd
    wide = adx > ady
    kd = _MOVE_INDEX[sx + 1, sy + 1]
    ks = np.where(wide, _MOVE_INDEX[sx + 1, 1], _MOVE_INDEX[1, sy + 1])
    kd0, ks0 = np.maximum(kd, 0), np.maximum(ks, 0)
    pa = np.broadcast_to(p[:, None], dx.shape)
    st_d = sy * w + sx
    st_s = np.where(wide, sx, sy * w)
    corner_d = np.clip(pa + nd * st_d, 0, grid.n_cells - 1)
    corner_s = np.clip(pa + ns * st_s, 0, grid.n_cells - 1)
    d_ok_a = (nd == 0) | (rays[pa, kd0] >= nd)
    s_ok_a = (ns == 0) | (rays[pa, ks0] >= ns)
    ok_diag_first = d_ok_a & ((ns == 0) | (rays[corner_d, ks0] >= ns))
    ok_straight_first = s_ok_a & ((nd == 0) | (rays[corner_s, kd0] >= nd))
    gain = (cum[None, :] - cum[:, None]) - (ns + np.sqrt(2.0) * nd)
    later = np.arange(n)[None, :] > np.arange(n)[:, None] + 1
    valid = later & (gain > 1e-9) & (ok_diag_first | ok_straight_first)
    far = n - 1 - np.argmax(valid[:, ::-1], axis=1)
    has = valid.any(axis=1)
    res = [p[:1]]
    a = 0
    while a < n - 1:
        if has[a]:
            b = int(far[a])
            res.append(_run_cells(grid, int(p[a]), int(p[b]), bool(ok_diag_first[a, b])))
            a = b
        else:
            res.append(p[a + 1 : a + 2])
            a += 1
    return np.concatenate(res)


# ------------------------------------------------------------------ run
def run(name: str, grid: GridMap, start: int, goal: int, *, params: AcoParams | None = None,
        rng: np.random.Generator | None = None) -> CellPlan:
    """Run one ACO variant from cell ``start`` to cell ``goal``.

    Parameters
    ----------
    name : str
        One of :data:`VARIANTS`.
    grid : GridMap
    start, goal : int
        Flat indices of free cells.
    params : AcoParams, optional
        Table 2 defaults when None.
    rng : numpy.random.Generator, optional
        Random source (a fresh ``default_rng(0)`` when None).

    Returns
    -------
    CellPlan
        Best path found, ``iterations`` run, 1-based ``best_iteration`` and
        the best length in cells after each iteration (``inf`` before the
        first success).

    Raises
    ------
    PlanningError
        NO_VALID_PATH when no ant reached the goal; INVALID_PLANNER for an
        unknown variant.
    """
    if name not in VARIANTS:
        raise PlanningError(ErrorCode.INVALID_PLANNER,
                            f"unknown ACO variant {name!r}; choose one of {', '.join(VARIANTS)}")
    params = params or AcoParams()
    rng = rng if rng is not None else np.random.default_rng(0)
    start, goal = int(start), int(goal)
    table = grid.neighbour_table
    improved = name in ("apf-aco", "geodesic-aco")
    heur = heuristic_table(name, grid, goal, params)
    tau = initial_pheromone(grid, start, goal, params, seeded=improved)
    if start == goal:
        return CellPlan(cells=np.array([start], dtype=np.int64), iterations=0,
                        best_iteration=0, history=[])

    m = int(params.n_ants)
    n_free = int(grid.free_flat.sum())
    cap = int(params.max_steps) or 4 * n_free
    depth = min(cap, n_free) + 1
    alpha = float(params.alpha)
    lam, tau0 = float(params.local_lambda), float(params.tau_0)
    rho = float(params.rho)
    ants = np.arange(m)
    n_cells = grid.n_cells
    best_len, best_path, best_iter = np.inf, None, 0
    history: list[float] = []
    stall = 0
    cache: dict[bytes, np.ndarray] = {}
    it = 0
    for it in range(1, int(params.n_iterations) + 1):
        stack = np.empty((m, depth), dtype=np.int64)
        cost = np.zeros((m, depth))
        stack[:, 0] = start
        sp = np.zeros(m, dtype=np.int64)
        visited = np.zeros(m * n_cells, dtype=bool)  # tabu, flat (ant, cell)
        visited[ants * n_cells + start] = True
        cur = np.full(m, start, dtype=np.int64)
        active = np.ones(m, dtype=bool)
        reached = np.zeros(m, dtype=bool)
        length = np.zeros(m)
        weight = (tau if alpha == 1.0 else tau**alpha) * heur  # numerators of Eqs. 12/19
        for _ in range(cap):
            idx = ants[active]
            if idx.size == 0:
                break
            r = rng.random(m)[idx]  # one draw per ant per step
            c = cur[idx]
            nb = table[c]
            w = weight[c] * ~visited[(idx * n_cells)[:, None] + nb]  # forbidden: weight 0
            cum = np.cumsum(w, axis=1)
            tot = cum[:, -1]
            has = tot > 0
            k = np.minimum((cum <= (r * tot)[:, None]).sum(axis=1), 7)
            if has.all():
                mv, km, cm, nxt = idx, k, c, nb[ants[: idx.size], k]
            else:
                mv, km, cm = idx[has], k[has], c[has]
                nxt = nb[has, km]
            if mv.size:
                if improved:
                    local_update(tau, cm, km, lam, tau0)  # Eq. 16
                    t = tau[cm, km]
                    weight[cm, km] = (t if alpha == 1.0 else t**alpha) * heur[cm, km]
                sp[mv] += 1
                stack[mv, sp[mv]] = nxt
                step_cost = MOVE_COST[km]
                cost[mv, sp[mv]] = step_cost
                length[mv] += step_cost
                cur[mv] = nxt
                visited[mv * n_cells + nxt] = True
                arrived = nxt == goal
                if arrived.any():
                    done = mv[arrived]
                    active[done] = False
                    reached[done] = True
            if not has.all():  # backtrack: pop the dead end, it stays tabu
                bt = idx[~has]
                length[bt] -= cost[bt, sp[bt]]
                sp[bt] -= 1
                dead = sp[bt] < 0
                active[bt[dead]] = False
                alive = bt[~dead]
                cur[alive] = stack[alive, sp[alive]]
        ok = np.nonzero(reached)[0]
        if ok.size:
            paths = [stack[a, : sp[a] + 1] for a in ok]
            lens = length[ok].copy()
            if improved and params.improve and params.improve_top > 0:
                for j in np.argsort(lens, kind="stable")[: params.improve_top]:
                    key = paths[j].tobytes()
                    if key not in cache:
                        cache[key] = shorten_path(grid, paths[j])
                    paths[j] = cache[key]
                    lens[j] = grid.path_length_cells(paths[j])
            j_best = int(np.argmin(lens))
            it_best, it_len = paths[j_best], float(lens[j_best])
            if improved:
                global_update_improved(tau, grid, it_best, it_len, float(np.max(length[ok])),
                                       rho, params.epsilon, params.tau_min, params.tau_max)
            else:
                global_update_classical(tau, grid, paths, lens, rho, params.q)
            if it_len < best_len - 1e-9:
                best_len, best_path, best_iter = it_len, it_best.copy(), it
                stall = 0
            else:
                stall += 1
        else:
            if not improved:
                tau *= 1.0 - rho
            stall += 1
        if improved:
            rho = adapt_volatility(rho, stall, params)  # Eq. 18
        history.append(float(best_len))
        if params.stop_after and best_path is not None and stall >= params.stop_after:
            break
    if best_path is None:
        raise PlanningError(
            ErrorCode.NO_VALID_PATH,
            f"{name}: no ant reached the goal in {it} iterations of {m} ants "
            f"(step cap {cap})")
    return CellPlan(cells=np.asarray(best_path, dtype=np.int64), iterations=it,
                    best_iteration=best_iter, history=history)
