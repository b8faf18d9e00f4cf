"""Paper section 3: classical and improved ant colony optimisation (ACO).

Ants walk the 8-connected grid (no corner cutting, moves from
:attr:`GridMap.neighbour_table`). Pheromone lives on directed edges, an array
``tau`` of shape (n_cells, 8) aligned with the neighbour table. All ``M`` ants
of an iteration move together as numpy arrays: one ``rng.random(M)`` draw per
step and a per-ant tabu mask (M, n_cells): a visited cell is never entered
again, so a path never repeats a cell (the ``allowed_k`` of Eq. 12). An ant
with no allowed move is in a dead end; with **backtracking** (switch
``backtrack``) it pops its own stack (the dead-end cell stays tabu) and goes
on, failing only when its stack empties (the goal is unreachable) or it
exceeds ``max_steps``; without it the ant dies there and is dropped from the
iteration.

Variants (:func:`run` ``name``):

``"aco"``
    The paper's classical baseline read literally: Eq. 13 ``eta_ij = 1/d_ij``
    (1 or 1/sqrt(2), no goal direction), uniform initial pheromone, global
    update Eqs. 14-15 by every ant that reached the goal.
``"aco-goal"``
    Classical with the common goal heuristic ``eta_j = 1/|X_j - X_g|``
    (Euclidean, in cells; 1/0.1 at the goal itself).
``"apf-aco-paper"``
    The paper's improved algorithm as it writes it (Eqs. 12, 16-19, Table 2
    parameters): Eq. 19 transition ``tau^alpha eta^beta eta_F^gamma`` with
    Eq. 13's ``eta_ij = 1/d_ij``, ``eta_F`` from the improved APF, initial
    pheromone raised near the improved-APF path, Eq. 16 local update with
    ``tau`` kept in ``[tau_min, tau_max]``, Eq. 17 quality-ant global update,
    Eq. 18 adaptive volatility. What it adds to the paper, because it could
    not run otherwise, and nothing else:

    * the mapping of ``eta_F`` (the paper calls it "heuristic information of
      the improved APF" and gives no formula): ``eta_F = max((1 + cos
      theta)/2, eta_f_floor)``, ``theta`` the angle between the move and the
      resultant force at cell ``i``. The floor is needed: without it the move
      straight against the force has probability 0 whatever its pheromone,
      and an ant whose only untried neighbour lies against the force is in
      an artificial dead end;
    * the values of what the paper names but leaves open: ``gamma``,
      ``epsilon``, ``lambda``, ``tau_0``, ``tau_min``/``tau_max``, ``T``,
      ``gamma_rho``, ``rho_min``, and what "near the APF path" and "higher"
      mean for the seeding (``seed_radius``, ``seed_boost``);
    * an iteration in which no ant reached the goal makes no Eq. 17 update
      (it has no best or worst ant) and counts as one without a better path
      for Eq. 18;
    * **backtracking out of dead ends** (``backtrack``): on. Without it an
      ant that walks into a dead end dies (the classical rule). On the two
      paper maps, the classic 20 x 20 map and the random-32-32-10 pairs the
      colony still finds paths, but on the corner queries of the Moving AI
      room-32-32-4 and maze-32-32-2 maps not one of the 50 x 30 ants
      arrives and the planner fails with NO_VALID_PATH on every seed tried
      (``agv-fleet bench planner-ablation``, row ``paper -backtrack``). A
      planner the fleet can be switched to must not fail where a path
      exists, so this one addition is in the paper's set;
      ``AcoParams(backtrack=False)`` gives the strictly literal colony.

    Not in it: the goal-distance term of the heuristic (``goal_heuristic``),
    the shortening of ant paths (``improve``) and the pruning of long walks
    (``prune``).
``"apf-aco"``
    ``apf-aco-paper`` plus our three additions (every switch on):

    * ``goal_heuristic``: ``eta_ij = 1/(d_ij + h_j)`` with ``h_j`` the octile
      distance from ``j`` to the goal (obstacle-free, purely geometric; an
      A*-style "cost so far plus estimate" of the move) instead of Eq. 13's
      ``1/d_ij``, which carries no goal direction;
    * ``improve``: the iteration's ``improve_top`` shortest ant paths are
      shortened geometrically before the update (see
      :func:`formation_planner.geometry.shorten_path`: cut to a later path
      cell that is an allowed neighbour; replace a sub-path by a free octile
      run when shorter). This looks only at the path's own cells and
      straight runs between them; no search over the map is made. It is
      what makes ``apf-aco`` reach the optimum at iteration 1;
    * ``prune``: an ant stops, as one that did not arrive, once its walked
      length passes ``prune_ratio`` (default 1.5) times the shortest length
      an ant has walked to the goal in an earlier iteration. Such an ant
      would at best add a long path to the update. In an iteration the
      colony waits for its slowest ant, and on room maps the slowest ants
      backtrack through the rooms for a thousand steps where the optimum
      is a hundred. Pruning makes the held-out room maps many times faster
      and their paths shorter (BENCHMARKS.md section 2b); the paths of
      the shipped and test fleets are the same with and without it.
``"geodesic-aco"``
    apf-aco with ``h_j`` the exact geodesic distance to the goal
    (:func:`formation_planner.exact.distance_field`): an improvement beyond
    the paper, separately named because it needs a full Dijkstra pass.

Switches. Each of ``goal_heuristic``, ``improve``, ``prune``, ``backtrack``,
``apf_heuristic``, ``apf_seeding`` and ``adaptive_rho`` is a field of
:class:`AcoParams`; None (the default) means "as the variant has it"
(:data:`VARIANT_SWITCHES`), True or False overrides it for ``apf-aco``,
``apf-aco-paper`` and ``geodesic-aco``. The classical variants accept only
``backtrack`` (their other switches are fixed; :func:`switches` refuses a
contradicting value). With every switch the same, ``apf-aco`` and
``apf-aco-paper`` are the same algorithm.

Eq. 17 uses ``L_best`` and ``L_worst`` over the same lengths: those of the
iteration's arrived ants after the shortening (when ``improve`` is on; only
the ``improve_top`` shortest are shortened, so ``L_worst`` is a raw ant
length whenever more than ``improve_top`` ants arrived). ``Q`` appears only
in Eq. 15, the classical deposit: the improved variants deposit
``epsilon * L_worst / L_best`` (Eq. 17) and do not use ``q``.

Large grids (our addition, every variant; parameters ``coarse_above`` and
``coarse_cells``). On a grid with more than ``coarse_above`` free cells
(a warehouse at 0.05 m per cell has ~10^6) the colony runs, as described
above, on the grid coarsened to at most ``coarse_cells`` free cells, and the
fine path is the shortest one inside the corridor of the colony's coarse
path (:mod:`formation_planner.multilevel`). Smaller grids, the paper's maps
among them, are planned at their own resolution as before.

Time limit. :func:`run` takes an optional ``deadline``: the colony stops at
the first iteration (or walk step) that ends after it and returns the best
path found so far, or raises TIMEOUT (207) when no ant has reached the goal.

Unreachable goals (every variant). A start and goal in different free
regions (:attr:`GridMap.components`, a labelling of the free cells, not a
path search) are refused with NO_VALID_PATH before any ant walks: a colony
cannot tell "no path" from "not found yet", and would spend every iteration
(or the whole time limit) on it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np
from scipy import ndimage

from agv_common.errors import ErrorCode, ParameterError, PlanningError
from agv_common.grid import MOVE_COST, MOVES, GridMap
from formation_planner.apf import ApfParams, apf_plan, force_field
from formation_planner.cellplan import CellPlan
from formation_planner.exact import distance_field, octile
from formation_planner.geometry import shorten_path
from formation_planner.multilevel import coarse_factor, plan_coarse_to_fine

__all__ = [
    "AcoParams",
    "AcoSwitches",
    "SWITCHES",
    "VARIANTS",
    "VARIANT_SWITCHES",
    "switches",
    "heuristic_table",
    "apf_factor",
    "initial_pheromone",
    "local_update",
    "global_update_classical",
    "global_update_improved",
    "adapt_volatility",
    "shorten_path",  # re-exported from formation_planner.geometry
    "run",
]

VARIANTS = ("aco", "aco-goal", "apf-aco", "apf-aco-paper", "geodesic-aco")
#: The variants with the improved rules (Eqs. 16-19) whose switches can all be set.
_IMPROVED = ("apf-aco", "apf-aco-paper", "geodesic-aco")
_UNIT_MOVES = MOVES / np.hypot(MOVES[:, 0], MOVES[:, 1])[:, None]


@dataclass(frozen=True)
class AcoParams:
    """ACO parameters; the first six are the paper's Table 2.

    The seven switches (``goal_heuristic``, ``improve``, ``prune``,
    ``backtrack``, ``apf_heuristic``, ``apf_seeding``, ``adaptive_rho``) choose the parts
    of the algorithm; None, their default, leaves each as the variant has it
    (:data:`VARIANT_SWITCHES`, module doc).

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
        Pheromone intensity ``Q`` of Eq. 15 (default 10). Used by the
        classical variants only: the improved ones deposit Eq. 17's
        ``epsilon * L_worst / L_best``, which has no ``Q``.
    gamma : float
        Exponent of the APF heuristic ``eta_F`` in Eq. 19 (default 2; the
        paper gives no value).
    eta_f_floor : float
        Lower bound of ``eta_F`` in (0, 1] so that moves against the force
        stay possible (default 0.05; module doc: needed to run at all).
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
    goal_heuristic : bool or None
        Switch: ``eta_ij = 1/(d_ij + h_j)`` with ``h_j`` the octile (geodesic
        for ``geodesic-aco``) distance to the goal instead of Eq. 13's
        ``1/d_ij``. Our addition; None: as the variant (on in ``apf-aco``,
        off in ``apf-aco-paper``).
    improve : bool or None
        Switch: geometric shortening of the best ``improve_top`` paths of
        each iteration before the update. Our addition; None: as the
        variant (on in ``apf-aco``, off in ``apf-aco-paper``).
    prune : bool or None
        Switch: an ant stops once its walked length passes ``prune_ratio``
        times the shortest walk to the goal of the earlier iterations. Our
        addition; None: as the variant (on in ``apf-aco``, off in
        ``apf-aco-paper``).
    backtrack : bool or None
        Switch: an ant in a dead end backtracks along its own path; False:
        it dies there (the classical rule). Not in the paper; None: on in
        every variant (module doc: why ``apf-aco-paper`` needs it).
    apf_heuristic : bool or None
        Switch: the factor ``eta_F^gamma`` of Eq. 19 from the improved APF;
        False: ``eta_F = 1``. The paper's; None: on in the APF variants.
    apf_seeding : bool or None
        Switch: initial pheromone raised near the improved-APF path (section
        3.3); False: uniform ``tau_init``. The paper's; None: on in the APF
        variants.
    adaptive_rho : bool or None
        Switch: Eq. 18 adaptive volatility; False: ``rho`` stays constant.
        The paper's; None: on in the APF variants.
    improve_top : int
        How many of an iteration's shortest ant paths are shortened (default 3).
    prune_ratio : float
        With ``prune``: the walked length, as a multiple > 1 of the shortest
        earlier walk to the goal, at which an ant stops (default 1.5).
    max_steps : int
        Step cap per ant per iteration (moves plus backtracks); 0 means
        ``4 * free cells`` (default 0).
    stop_after : int
        Optional convergence stop: end after this many iterations without a
        better path; 0 (default) runs all ``n_iterations``.
    coarse_above : int
        Coarse-to-fine (module doc): grids with more free cells than this
        are planned on a coarsened copy (default 16384, a free 128 x 128
        grid; 0: never).
    coarse_cells : int
        The most free cells of that coarsened copy (default 4096): its block
        side is the smallest integer that brings the free cells to at most
        this many.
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
    goal_heuristic: bool | None = None
    improve: bool | None = None
    prune: bool | None = None
    backtrack: bool | None = None
    apf_heuristic: bool | None = None
    apf_seeding: bool | None = None
    adaptive_rho: bool | None = None
    improve_top: int = 3
    prune_ratio: float = 1.5
    max_steps: int = 0
    stop_after: int = 0
    coarse_above: int = 16384
    coarse_cells: int = 4096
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
        if not np.isfinite(float(self.prune_ratio)) or float(self.prune_ratio) <= 1.0:
            raise bad("prune_ratio", "must be a finite number > 1")
        if int(self.coarse_cells) < 1:
            raise bad("coarse_cells", "must be an integer >= 1")
        for name in ("seed_radius", "stagnation_T", "max_steps", "stop_after", "improve_top", "coarse_above"):
            if int(getattr(self, name)) < 0:
                raise bad(name, "must be an integer >= 0")
        if not isinstance(self.apf, ApfParams):
            raise bad("apf", "must be an ApfParams")
        for name in SWITCHES:
            if getattr(self, name) is not None and not isinstance(getattr(self, name), bool | np.bool_):
                raise bad(name, "must be True, False or None (as the variant)")


#: The names of the switches, fields of both :class:`AcoParams` and :class:`AcoSwitches`.
SWITCHES = ("goal_heuristic", "improve", "prune", "backtrack", "apf_heuristic", "apf_seeding", "adaptive_rho")


@dataclass(frozen=True)
class AcoSwitches:
    """The switches of one run, each resolved to a bool (:func:`switches`).

    Attributes
    ----------
    goal_heuristic : bool
        Goal-distance term in ``eta`` (ours).
    improve : bool
        Shortening of the best ant paths (ours).
    prune : bool
        Ants stop once their walk is ``prune_ratio`` x the best (ours).
    backtrack : bool
        Backtracking out of dead ends (ours; False: ants die there).
    apf_heuristic : bool
        ``eta_F`` of Eq. 19 (paper).
    apf_seeding : bool
        APF-seeded initial pheromone (paper, section 3.3).
    adaptive_rho : bool
        Eq. 18 adaptive volatility (paper).
    """

    goal_heuristic: bool
    improve: bool
    prune: bool
    backtrack: bool
    apf_heuristic: bool
    apf_seeding: bool
    adaptive_rho: bool


#: Each variant's own switches (what None in :class:`AcoParams` stands for).
#: ``aco-goal``'s goal term is its own ``1/|X_j - X_g|``.
VARIANT_SWITCHES = MappingProxyType({
    "aco": AcoSwitches(goal_heuristic=False, improve=False, prune=False, backtrack=True, apf_heuristic=False,
                       apf_seeding=False, adaptive_rho=False),
    "aco-goal": AcoSwitches(goal_heuristic=True, improve=False, prune=False, backtrack=True, apf_heuristic=False,
                            apf_seeding=False, adaptive_rho=False),
    "apf-aco": AcoSwitches(goal_heuristic=True, improve=True, prune=True, backtrack=True, apf_heuristic=True,
                           apf_seeding=True, adaptive_rho=True),
    "apf-aco-paper": AcoSwitches(goal_heuristic=False, improve=False, prune=False, backtrack=True, apf_heuristic=True,
                                 apf_seeding=True, adaptive_rho=True),
    "geodesic-aco": AcoSwitches(goal_heuristic=True, improve=True, prune=True, backtrack=True, apf_heuristic=True,
                                apf_seeding=True, adaptive_rho=True),
})


def _unknown_variant(name: str) -> PlanningError:
    return PlanningError(ErrorCode.INVALID_PLANNER,
                         f"unknown ACO variant {name!r}; choose one of {', '.join(VARIANTS)}")


def switches(name: str, params: AcoParams) -> AcoSwitches:
    """The switches variant ``name`` runs with: its own
    (:data:`VARIANT_SWITCHES`), each replaced by the value ``params`` sets
    (not None).

    Parameters
    ----------
    name : str
        One of :data:`VARIANTS`.
    params : AcoParams

    Returns
    -------
    AcoSwitches

    Raises
    ------
    PlanningError
        INVALID_PLANNER for an unknown ``name``.
    ParameterError
        For a classical variant (``aco``, ``aco-goal``) given a switch other
        than ``backtrack`` that contradicts its fixed value.
    """
    if name not in VARIANT_SWITCHES:
        raise _unknown_variant(name)
    own = VARIANT_SWITCHES[name]
    changes = {k: bool(getattr(params, k)) for k in SWITCHES if getattr(params, k) is not None}
    if name not in _IMPROVED:
        wrong = sorted(k for k, v in changes.items() if k != "backtrack" and v != getattr(own, k))
        if wrong:
            raise ParameterError(f"AcoParams.{wrong[0]}={changes[wrong[0]]} does not apply to the classical "
                                 f"variant {name!r} (only backtrack does; use an APF variant)")
    return replace(own, **changes)


# ------------------------------------------------------------- heuristics
def heuristic_table(name: str, grid: GridMap, goal: int, params: AcoParams) -> np.ndarray:
    """The heuristic factor ``eta^beta`` (times ``eta_F^gamma`` when the
    switch ``apf_heuristic`` is on) of every directed edge, shape
    (n_cells, 8); 0 on forbidden moves.

    In the improved variants ``eta_ij = 1/d_ij`` (Eq. 13) with
    ``goal_heuristic`` off, ``1/(d_ij + h_j)`` with it on (module doc).

    Raises
    ------
    PlanningError
        INVALID_PLANNER for an unknown ``name``.
    ParameterError
        As :func:`switches`.
    """
    sw = switches(name, params)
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
    if not sw.goal_heuristic:
        eta = 1.0 / d  # eta_ij of Eq. 19 = Eq. 13 as the paper writes it
    else:
        if name == "geodesic-aco":
            hj = np.asarray(distance_field(grid, goal), dtype=float)
        else:
            hj = octile(grid, goal)
        with np.errstate(divide="ignore"):
            eta = 1.0 / (d + hj[tgt])  # switch goal_heuristic: our eta_ij (module doc)
        eta = np.where(np.isfinite(eta), eta, 0.0)
    if not sw.apf_heuristic:
        return np.where(valid, eta**params.beta, 0.0)
    return np.where(valid, eta**params.beta * apf_factor(grid, goal, params)**params.gamma, 0.0)  # Eq. 19


def apf_factor(grid: GridMap, goal: int, params: AcoParams) -> np.ndarray:
    """``eta_F`` of Eq. 19 for every directed edge, shape (n_cells, 8):
    ``max((1 + cos theta)/2, eta_f_floor)``, ``theta`` the angle between the
    move and the improved-APF resultant force at its cell
    (:func:`formation_planner.apf.force_field`); 1 where the force is zero.
    Forbidden moves get a value too (the caller masks them)."""
    f = force_field(grid, grid.cells_to_world([goal])[0], params.apf)
    norm = np.hypot(f[:, 0], f[:, 1])
    u = np.divide(f, norm[:, None], out=np.zeros_like(f), where=norm[:, None] > 0)
    cos = u @ _UNIT_MOVES.T  # (n_cells, 8)
    eta_f = np.maximum(0.5 * (1.0 + cos), params.eta_f_floor)  # APF heuristic of Eq. 19
    eta_f[norm == 0] = 1.0
    return eta_f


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


# ------------------------------------------------------------------ run
# run() is split into named steps: _colony (set-up of the tables), _walk (one
# iteration's ant walks, built from _roulette, _advance and _backtrack),
# _update (one iteration's pheromone and best-path updates) and _converged
# (the stopping rule). The random draws are those of the walk alone: one
# rng.random(M) per step, in step order.
@dataclass
class _Colony:
    """What one run keeps fixed (set up by :func:`_colony`), plus the pheromone
    ``tau`` that the updates change in place."""

    grid: GridMap
    start: int
    goal: int
    params: AcoParams
    improved: bool  # apf-aco(-paper) / geodesic-aco: Eqs. 16-19 instead of 13-15
    sw: AcoSwitches  # the run's switches
    heur: np.ndarray  # heuristic factor per directed edge, shape (n_cells, 8)
    tau: np.ndarray  # pheromone per directed edge, shape (n_cells, 8)
    m: int  # ants per iteration
    cap: int  # step cap per ant per iteration (moves plus backtracks)
    depth: int  # stack depth: the longest loop-free path plus one
    alpha: float
    lam: float  # lambda of Eq. 16
    tau0: float  # tau_0 of Eq. 16
    ants: np.ndarray  # arange(m)


def _colony(name: str, grid: GridMap, start: int, goal: int, params: AcoParams) -> _Colony:
    """Set-up of a run: heuristic and initial pheromone tables and the sizes."""
    improved = name in _IMPROVED
    sw = switches(name, params)
    heur = heuristic_table(name, grid, goal, params)
    tau = initial_pheromone(grid, start, goal, params, seeded=sw.apf_seeding)
    m = int(params.n_ants)
    n_free = int(grid.free_flat.sum())
    cap = int(params.max_steps) or 4 * n_free
    return _Colony(grid=grid, start=start, goal=goal, params=params, improved=improved, sw=sw,
                   heur=heur, tau=tau, m=m, cap=cap, depth=min(cap, n_free) + 1,
                   alpha=float(params.alpha), lam=float(params.local_lambda), tau0=float(params.tau_0),
                   ants=np.arange(m))


@dataclass
class _Walk:
    """The ``M`` ants of one iteration, moving together (module doc).

    Ant ``a``'s current path is ``stack[a, : sp[a] + 1]``; ``cost[a, j]`` is
    the cost of the move onto ``stack[a, j]`` (taken back on a backtrack) and
    ``length[a]`` their sum. ``visited`` is the tabu mask, flat (ant, cell).
    """

    stack: np.ndarray
    cost: np.ndarray
    sp: np.ndarray
    visited: np.ndarray
    cur: np.ndarray
    active: np.ndarray
    reached: np.ndarray
    length: np.ndarray

    @classmethod
    def at_start(cls, col: _Colony) -> _Walk:
        """All ants on the start cell, which is tabu for each of them."""
        m, n_cells = col.m, col.grid.n_cells
        stack = np.empty((m, col.depth), dtype=np.int64)
        stack[:, 0] = col.start
        visited = np.zeros(m * n_cells, dtype=bool)
        visited[col.ants * n_cells + col.start] = True
        return cls(stack=stack, cost=np.zeros((m, col.depth)), sp=np.zeros(m, dtype=np.int64),
                   visited=visited, cur=np.full(m, col.start, dtype=np.int64),
                   active=np.ones(m, dtype=bool), reached=np.zeros(m, dtype=bool), length=np.zeros(m))


def _roulette(w: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roulette-wheel choice of a move per ant: transition probabilities of
    Eqs. 12/19, ``w`` the numerators (0 on forbidden moves), ``r`` uniform
    draws. Returns (ant has an allowed move, chosen column)."""
    cum = np.cumsum(w, axis=1)
    tot = cum[:, -1]
    has = tot > 0
    k = np.minimum((cum <= (r * tot)[:, None]).sum(axis=1), 7)
    return has, k


def _advance(col: _Colony, walk: _Walk, weight: np.ndarray, mv: np.ndarray, km: np.ndarray,
             cm: np.ndarray, nxt: np.ndarray) -> None:
    """Ants ``mv`` take move column ``km`` from cell ``cm`` to cell ``nxt``;
    the improved variants apply the local update on each crossed edge."""
    if col.improved:
        local_update(col.tau, cm, km, col.lam, col.tau0)  # Eq. 16
        t = col.tau[cm, km]
        weight[cm, km] = (t if col.alpha == 1.0 else t**col.alpha) * col.heur[cm, km]
    sp = walk.sp
    sp[mv] += 1
    walk.stack[mv, sp[mv]] = nxt
    step_cost = MOVE_COST[km]
    walk.cost[mv, sp[mv]] = step_cost
    walk.length[mv] += step_cost
    walk.cur[mv] = nxt
    walk.visited[mv * col.grid.n_cells + nxt] = True
    arrived = nxt == col.goal
    if arrived.any():
        done = mv[arrived]
        walk.active[done] = False
        walk.reached[done] = True


def _backtrack(walk: _Walk, bt: np.ndarray) -> None:
    """Ants ``bt`` have no allowed move: pop the dead end (it stays tabu); an
    ant whose stack empties stops."""
    sp = walk.sp
    walk.length[bt] -= walk.cost[bt, sp[bt]]
    sp[bt] -= 1
    dead = sp[bt] < 0
    walk.active[bt[dead]] = False
    alive = bt[~dead]
    walk.cur[alive] = walk.stack[alive, sp[alive]]


#: Walk steps between two looks at the clock.
_CLOCK_STEPS = 256


def _walk(col: _Colony, rng: np.random.Generator, deadline: float | None = None,
          prune_len: float = np.inf) -> _Walk:
    """One iteration's walk: every ant moves until it reaches the goal, its
    stack empties, the step cap ``col.cap`` is spent or its walked length
    passes ``prune_len`` (cells); all stop when the clock
    (``time.monotonic``) passes ``deadline``."""
    walk = _Walk.at_start(col)
    table = col.grid.neighbour_table
    n_cells = col.grid.n_cells
    weight = (col.tau if col.alpha == 1.0 else col.tau**col.alpha) * col.heur  # numerators of Eqs. 12/19
    for step in range(col.cap):
        idx = col.ants[walk.active]
        if idx.size == 0:
            break
        if deadline is not None and step % _CLOCK_STEPS == 0 and time.monotonic() > deadline:
            break
        r = rng.random(col.m)[idx]  # one draw per ant per step
        c = walk.cur[idx]
        nb = table[c]
        has, k = _roulette(weight[c] * ~walk.visited[(idx * n_cells)[:, None] + nb], r)  # forbidden: weight 0
        if has.all():
            mv, km, cm, nxt = idx, k, c, nb[col.ants[: idx.size], k]
        else:
            mv, km, cm = idx[has], k[has], c[has]
            nxt = nb[has, km]
        if mv.size:
            _advance(col, walk, weight, mv, km, cm, nxt)
            if prune_len < np.inf:  # switch prune (module doc)
                walk.active[mv[walk.length[mv] > prune_len]] = False
        if not has.all():
            if col.sw.backtrack:
                _backtrack(walk, idx[~has])
            else:  # switch backtrack off: an ant in a dead end dies (the classical rule)
                walk.active[idx[~has]] = False
    return walk


@dataclass
class _Search:
    """What one run carries from iteration to iteration."""

    rho: float  # current global evaporation (Eq. 18 adapts it)
    best_len: float = np.inf
    best_path: np.ndarray | None = None
    best_iter: int = 0
    stall: int = 0  # iterations without a better path
    history: list[float] = field(default_factory=list)
    raw_best_len: float = np.inf  # shortest ant-walked length (before shortening)
    raw_best_iter: int = 0
    raw_history: list[float] = field(default_factory=list)
    arrived: list[int] = field(default_factory=list)  # ants at the goal per iteration
    cache: dict[bytes, np.ndarray] = field(default_factory=dict)  # shorten_path results by path bytes


def _iteration_paths(col: _Colony, walk: _Walk, ok: np.ndarray,
                     cache: dict[bytes, np.ndarray]) -> tuple[list[np.ndarray], np.ndarray]:
    """Paths and lengths in cells of the ants ``ok`` that reached the goal; in
    with the switch ``improve`` the ``improve_top`` shortest are first shortened."""
    params = col.params
    paths = [walk.stack[a, : walk.sp[a] + 1] for a in ok]
    lens = walk.length[ok].copy()
    if col.sw.improve and params.improve_top > 0:
        for j in np.argsort(lens, kind="stable")[: params.improve_top]:
            key = paths[j].tobytes()
            if key not in cache:
                cache[key] = shorten_path(col.grid, paths[j])
            paths[j] = cache[key]
            lens[j] = col.grid.path_length_cells(paths[j])
    return paths, lens


def _update(col: _Colony, walk: _Walk, state: _Search, it: int) -> None:
    """One iteration's updates after the walk: global pheromone update, best
    path so far, adaptive volatility, history."""
    params, tau = col.params, col.tau
    ok = np.nonzero(walk.reached)[0]
    state.arrived.append(int(ok.size))
    if ok.size:
        raw = float(np.min(walk.length[ok]))
        if raw < state.raw_best_len - 1e-9:
            state.raw_best_len, state.raw_best_iter = raw, it
        paths, lens = _iteration_paths(col, walk, ok, state.cache)
        j_best = int(np.argmin(lens))
        it_best, it_len = paths[j_best], float(lens[j_best])
        if col.improved:  # Eq. 17, L_best and L_worst over the same lengths (module doc)
            global_update_improved(tau, col.grid, it_best, it_len, float(np.max(lens)),
                                   state.rho, params.epsilon, params.tau_min, params.tau_max)
        else:  # Eqs. 14-15
            global_update_classical(tau, col.grid, paths, lens, state.rho, params.q)
        if it_len < state.best_len - 1e-9:
            state.best_len, state.best_path, state.best_iter = it_len, it_best.copy(), it
            state.stall = 0
        else:
            state.stall += 1
    else:
        if not col.improved:
            tau *= 1.0 - state.rho  # Eq. 14 with no depositing ant
        state.stall += 1
    if col.improved and col.sw.adaptive_rho:
        state.rho = adapt_volatility(state.rho, state.stall, params)  # Eq. 18
    state.history.append(float(state.best_len))
    state.raw_history.append(float(state.raw_best_len))


def _converged(params: AcoParams, state: _Search) -> bool:
    """The optional stopping rule: a path is known and ``stop_after``
    iterations in a row did not improve it (never when ``stop_after`` is 0)."""
    return bool(params.stop_after and state.best_path is not None and state.stall >= params.stop_after)


def run(name: str, grid: GridMap, start: int, goal: int, *, params: AcoParams | None = None,
        rng: np.random.Generator | None = None, deadline: float | None = None) -> CellPlan:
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
    deadline : float, optional
        ``time.monotonic()`` value after which the colony stops with the
        best path so far (module doc, "Time limit").

    Returns
    -------
    CellPlan
        Best path found, ``iterations`` run, 1-based ``best_iteration`` and
        the best length in cells after each iteration (``inf`` before the
        first success); the same for the ant-walked paths before shortening
        (``raw_best_iteration``, ``raw_history``) and the ants that arrived
        in each iteration. On a grid planned coarse-to-fine (module doc,
        "Large grids") these describe the coarse colony, in coarse cells,
        and ``coarse_factor`` is the block side it used.

    Raises
    ------
    PlanningError
        NO_VALID_PATH when the goal is walled off from the start (module doc,
        "Unreachable goals") or no ant reached the goal; TIMEOUT when none had
        at the deadline; INVALID_PLANNER for an unknown variant.
    ParameterError
        For a switch that does not apply to the variant (:func:`switches`).
    """
    if name not in VARIANTS:
        raise _unknown_variant(name)
    params = params or AcoParams()
    rng = rng if rng is not None else np.random.default_rng(0)
    start, goal = int(start), int(goal)
    switches(name, params)  # refuse a bad switch before any work
    if not grid.connected(start, goal):  # module doc, "Unreachable goals"
        raise PlanningError(ErrorCode.NO_VALID_PATH,
                            f"{name}: the goal is walled off from the start (no free route joins them)")
    factor = coarse_factor(int(grid.free_flat.sum()), int(params.coarse_above), int(params.coarse_cells))
    if factor == 1 or start == goal:
        return _run_level(name, grid, start, goal, params, rng, deadline)
    level_params = replace(params, coarse_above=0)
    cp, level = plan_coarse_to_fine(
        grid, start, goal, factor,
        lambda g, s, t: _run_level(name, g, s, t, level_params, rng, deadline))
    cp.coarse_factor = level.factor
    return cp


def _run_level(name: str, grid: GridMap, start: int, goal: int, params: AcoParams,
               rng: np.random.Generator, deadline: float | None) -> CellPlan:
    """:func:`run` on ``grid`` itself (no coarsening)."""
    col = _colony(name, grid, start, goal, params)
    if start == goal:
        return CellPlan(cells=np.array([start], dtype=np.int64), iterations=0,
                        best_iteration=0, history=[])
    state = _Search(rho=float(params.rho))
    it = 0
    timed_out = False
    for it in range(1, int(params.n_iterations) + 1):
        prune_len = float(params.prune_ratio) * state.raw_best_len if col.sw.prune else np.inf
        walk = _walk(col, rng, deadline, prune_len)
        _update(col, walk, state, it)
        timed_out = deadline is not None and time.monotonic() > deadline
        if timed_out or _converged(params, state):
            break
    if state.best_path is None:
        if timed_out:
            raise PlanningError(
                ErrorCode.TIMEOUT,
                f"{name}: no ant reached the goal before the time limit ({it} iterations of {col.m} ants)")
        raise PlanningError(
            ErrorCode.NO_VALID_PATH,
            f"{name}: no ant reached the goal in {it} iterations of {col.m} ants "
            f"(step cap {col.cap})")
    return CellPlan(cells=np.asarray(state.best_path, dtype=np.int64), iterations=it,
                    best_iteration=state.best_iter, history=state.history,
                    raw_best_iteration=state.raw_best_iter, raw_history=state.raw_history,
                    arrived=state.arrived, timed_out=timed_out)
