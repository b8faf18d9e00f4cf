"""Communication graph of a leader-follower formation (paper section 4.1).

Convention (the paper's): an edge ``(i, j)`` means ``a_ij = 1``, robot ``i``
*receives* robot ``j``'s state (information flows from ``j`` to ``i``).
Hence the in-degree ``d_i = sum_j a_ij`` counts whom ``i`` listens to, the
out-degree ``d_i^o = sum_j a_ji`` counts who listens to ``i``, ``D =
diag(d_i)`` and the Laplacian is ``L = D - A`` (Eq. 21).

Which spectrum predicts what
----------------------------
Two discrete closed loops are of interest, both ``e(k+1) = (I - eps M) e(k)``
for the *disagreement* ``e``:

* **Leader-follower** (``grounded=True``, what the fleet runs). The leader
  ignores its neighbours (it tracks the path), so its row of the closed loop
  is not ``-L``. Writing ``e_i = x_i - x_leader - r_leader,i`` (position error
  against the slot) the follower errors obey ``e_f(k+1) = (I - eps L_ff)
  e_f(k)`` while the leader is still, where ``L_ff`` is the follower block of
  ``L`` (rows and columns of the followers: the *grounded* Laplacian). It is
  non-singular exactly when every follower is reachable from the leader
  (spanning tree rooted at the leader), and the per-step contraction factor is
  its spectral radius ``max |1 - eps mu_i|`` over the eigenvalues ``mu_i`` of
  ``L_ff`` (all non-zero).
* **Leaderless consensus** (``grounded=False``): every robot runs Eq. 26-27,
  ``x(k+1) = (I - eps L) x(k)``. ``L`` has one zero eigenvalue (the consensus
  value) and the disagreement from the consensus value contracts per step by
  ``max |1 - eps lambda_i|`` over the non-zero eigenvalues of ``L``.

Both factors are *asymptotic* rates (spectral radii). When the dominant
eigenvalue is defective (a directed chain: ``L_ff`` is one Jordan block of
eigenvalue 1), the per-step ratio ``|e(k+1)| / |e(k)|`` approaches the factor
only like ``(k + 1) / (k + 1 - m)`` for a block of size ``m``, so measure it
late (see ``agv_fleet/bench_formation.py``).

The gain check asks both ``eps * max in-degree < 1`` (``I - eps L`` is then a
non-negative, row-(sub)stochastic matrix) and contraction factor ``< 1``.

Errors: every structural problem raises :class:`GraphError`, a subclass of
:class:`agv_common.errors.ParameterError` (so of ``ValueError``); all of
``formation_control`` raises ``ParameterError`` or this subclass.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from agv_common.errors import ParameterError

__all__ = ["CommGraph", "GraphError", "bidirectional"]


class GraphError(ParameterError):
    """The communication graph or a gain checked against it is invalid."""


def bidirectional(pairs: Iterable[tuple[str, str]]) -> tuple[tuple[str, str], ...]:
    """Edge list in which each pair ``(i, j)`` is used in both directions.

    Parameters
    ----------
    pairs : iterable of (str, str)
        Undirected links.

    Returns
    -------
    tuple of (str, str)
        ``(i, j), (j, i)`` for every pair, in order.
    """
    out: list[tuple[str, str]] = []
    for i, j in pairs:
        out.extend([(i, j), (j, i)])
    return tuple(out)


def _sorted_eigenvalues(m: np.ndarray) -> np.ndarray:
    """Eigenvalues sorted by (real, imag); real dtype when all are real."""
    if m.size == 0:
        return np.zeros(0)
    ev = np.linalg.eigvals(m)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    if np.all(np.abs(ev.imag) < 1e-9):
        return np.ascontiguousarray(ev.real)
    return ev


@dataclass(frozen=True, eq=False)
class CommGraph:
    """Directed communication graph over named robots with a leader.

    Parameters
    ----------
    names : sequence of str
        Robot names; their order fixes the row/column order of every matrix.
    edges : sequence of (str, str)
        ``(i, j)``: robot ``i`` receives robot ``j``'s state (``a_ij = 1``).
    leader : str
        The leader's name; it must be the root of a spanning tree: every
        robot reachable from it along the information flow. Edges into the
        leader are allowed (they show up in ``L``) but the leader law does not
        use them.

    Raises
    ------
    GraphError
        Empty name list, duplicate or non-string names, unknown leader,
        malformed edges, an unknown robot name in an edge, a self-loop, a
        duplicate edge, or robots cut off from the leader (they are named).
    """

    names: tuple[str, ...]
    edges: tuple[tuple[str, str], ...]
    leader: str

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if len(names) == 0:
            raise GraphError("empty graph: no robot names given")
        for n in names:
            if not isinstance(n, str) or not n:
                raise GraphError(f"robot names must be non-empty strings, got {n!r}")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise GraphError(f"duplicate robot names: {', '.join(dup)}")
        if self.leader not in names:
            raise GraphError(f"leader {self.leader!r} is not one of the robots {list(names)}")
        known = set(names)
        edges: list[tuple[str, str]] = []
        seen: set[tuple[str, str]] = set()
        for e in self.edges:
            if isinstance(e, str) or len(e) != 2:
                raise GraphError(f"an edge must be a pair (receiver, sender), got {e!r}")
            i, j = e
            for n in (i, j):
                if n not in known:
                    raise GraphError(f"edge ({i!r}, {j!r}) names unknown robot {n!r}; "
                                     f"robots are {list(names)}")
            if i == j:
                raise GraphError(f"self-loop ({i!r}, {j!r}): a robot cannot listen to itself")
            if (i, j) in seen:
                raise GraphError(f"duplicate edge ({i!r}, {j!r}): the graph is simple")
            seen.add((i, j))
            edges.append((i, j))
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "edges", tuple(edges))
        cut = [n for n, h in zip(names, self.hops, strict=True) if h < 0]
        if cut:
            what = "the graph has no edges; " if not edges else ""
            raise GraphError(
                f"{what}no spanning tree rooted at leader {self.leader!r}: robots cut off "
                f"from it (no information path from the leader): {', '.join(cut)}")

    # ------------------------------------------------------------ structure
    @property
    def n(self) -> int:
        """Number of robots."""
        return len(self.names)

    @cached_property
    def index(self) -> dict[str, int]:
        """Row/column index of each robot name."""
        return {n: k for k, n in enumerate(self.names)}

    @property
    def leader_index(self) -> int:
        """Row/column index of the leader."""
        return self.index[self.leader]

    @cached_property
    def followers(self) -> tuple[str, ...]:
        """Every robot but the leader, in ``names`` order."""
        return tuple(n for n in self.names if n != self.leader)

    @cached_property
    def follower_indices(self) -> np.ndarray:
        """Indices of the followers, shape (N-1,)."""
        return np.array([self.index[n] for n in self.followers], dtype=np.int64)

    @cached_property
    def adjacency(self) -> np.ndarray:
        """Adjacency ``A`` (N, N): ``A[i, j] = 1`` when ``i`` receives ``j``."""
        a = np.zeros((self.n, self.n))
        for i, j in self.edges:
            a[self.index[i], self.index[j]] = 1.0
        a.setflags(write=False)
        return a

    @cached_property
    def in_degree(self) -> np.ndarray:
        """In-degrees ``d_i = sum_j a_ij`` (Eq. 20), shape (N,)."""
        return self.adjacency.sum(axis=1)

    @cached_property
    def out_degree(self) -> np.ndarray:
        """Out-degrees ``d_i^o = sum_j a_ji`` (Eq. 20), shape (N,)."""
        return self.adjacency.sum(axis=0)

    @cached_property
    def degree_matrix(self) -> np.ndarray:
        """``D = diag(d_i)``, shape (N, N)."""
        return np.diag(self.in_degree)

    @cached_property
    def laplacian(self) -> np.ndarray:
        """Laplacian ``L = D - A`` (Eq. 21), shape (N, N)."""
        lap = self.degree_matrix - self.adjacency
        lap.setflags(write=False)
        return lap

    @cached_property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``L`` sorted by (real, imaginary) part; float dtype
        when all are real, complex otherwise. ``eigenvalues[0] == 0``."""
        return _sorted_eigenvalues(self.laplacian)

    @cached_property
    def grounded_laplacian(self) -> np.ndarray:
        """Follower block ``L_ff`` of ``L``, shape (N-1, N-1), rows and
        columns in ``followers`` order (the leader-follower closed loop)."""
        f = self.follower_indices
        return self.laplacian[np.ix_(f, f)]

    @cached_property
    def grounded_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of :attr:`grounded_laplacian`, sorted; all have a
        positive real part (spanning tree rooted at the leader)."""
        return _sorted_eigenvalues(self.grounded_laplacian)

    @cached_property
    def hops(self) -> np.ndarray:
        """Hop distance of each robot from the leader along the information
        flow (leader 0, its direct listeners 1, ...), -1 if unreachable;
        shape (N,) in ``names`` order."""
        index = {n: k for k, n in enumerate(self.names)}
        listeners: list[list[int]] = [[] for _ in self.names]
        for i, j in self.edges:
            listeners[index[j]].append(index[i])
        hops = np.full(len(self.names), -1, dtype=np.int64)
        root = index[self.leader]
        hops[root] = 0
        queue = deque([root])
        while queue:
            j = queue.popleft()
            for i in listeners[j]:
                if hops[i] < 0:
                    hops[i] = hops[j] + 1
                    queue.append(i)
        hops.setflags(write=False)
        return hops

    def neighbours(self, name: str) -> tuple[str, ...]:
        """Whom ``name`` listens to (``j`` with ``a_ij = 1``), in ``names`` order.

        Raises
        ------
        GraphError
            If ``name`` is not a robot of the graph.
        """
        i = self._idx(name)
        return tuple(self.names[j] for j in np.flatnonzero(self.adjacency[i]))

    def heading_weights(self, name: str) -> np.ndarray:
        """Weights over :meth:`neighbours` for the formation-heading estimate.

        1 for the neighbours one hop closer to the leader than ``name`` (for a
        direct listener of the leader: the leader alone), 0 for the others.
        Heading information therefore flows down a tree rooted at the leader,
        with no feedback loop (see :func:`formation_control.consensus.formation_heading`).
        The leader gets an all-zero vector (it uses its own yaw).

        Returns
        -------
        numpy.ndarray, shape (len(neighbours(name)),)
        """
        return self._is_reference(self._idx(name)).astype(float)

    def references(self) -> list[np.ndarray]:
        """Per robot (``names`` order), the indices of its reference
        neighbours: those with weight 1 in :meth:`heading_weights` (none for
        the leader). Read-only arrays, computed once per graph."""
        return list(self._references)

    @cached_property
    def _references(self) -> tuple[np.ndarray, ...]:
        refs = tuple(np.flatnonzero(self.adjacency[i])[self._is_reference(i)] for i in range(len(self.names)))
        for r in refs:
            r.flags.writeable = False
        return refs

    def _is_reference(self, i: int) -> np.ndarray:
        """Over robot ``i``'s neighbours (index order): True for those one hop
        nearer the leader than ``i`` (none for the leader)."""
        nb = np.flatnonzero(self.adjacency[i])
        if i == self.leader_index:
            return np.zeros(nb.size, dtype=bool)
        return self.hops[nb] == self.hops[i] - 1

    def _idx(self, name: str) -> int:
        try:
            return self.index[name]
        except KeyError:
            raise GraphError(f"unknown robot {name!r}; robots are {list(self.names)}") from None

    # ------------------------------------------------------------ gains
    def max_in_degree(self, grounded: bool = True) -> float:
        """Largest in-degree, over the followers (``grounded``) or all robots."""
        d = self.in_degree[self.follower_indices] if grounded else self.in_degree
        return float(d.max()) if d.size else 0.0

    def predicted_contraction(self, epsilon: float, grounded: bool = True) -> float:
        """Per-step contraction factor of the disagreement under Eq. 26-27.

        Parameters
        ----------
        epsilon : float
            Consensus gain per step (> 0).
        grounded : bool, optional
            True (default): leader-follower, spectral radius of
            ``I - eps L_ff`` (follower errors against their slots while the
            leader is still). False: leaderless consensus,
            ``max |1 - eps lambda_i|`` over the non-zero eigenvalues of ``L``.

        Returns
        -------
        float
            The factor; ``< 1`` means the disagreement shrinks. 0 for a
            graph without followers.
        """
        eps = float(epsilon)
        if grounded:
            ev = self.grounded_eigenvalues
        else:
            ev = self.eigenvalues
            ev = np.delete(ev, int(np.argmin(np.abs(ev)))) if ev.size else ev
        if ev.size == 0:
            return 0.0
        return float(np.max(np.abs(1.0 - eps * ev)))

    def check_gain(self, epsilon: float, grounded: bool = True) -> float:
        """Check the discrete gain ``epsilon`` against the graph.

        Parameters
        ----------
        epsilon : float
            Consensus gain per step.
        grounded : bool, optional
            As in :meth:`predicted_contraction` (default True); the in-degree
            bound then runs over the followers only.

        Returns
        -------
        float
            The predicted contraction factor.

        Raises
        ------
        GraphError
            If ``epsilon`` is not finite and > 0, ``epsilon * max in-degree >=
            1``, or the contraction factor is ``>= 1`` (the numbers are given).
        """
        eps = float(epsilon)
        if not np.isfinite(eps) or eps <= 0.0:
            raise GraphError(f"epsilon must be a finite number > 0, got {epsilon!r}")
        dmax = self.max_in_degree(grounded)
        if eps * dmax >= 1.0:
            raise GraphError(f"unstable gain: epsilon * max in-degree = {eps:g} * {dmax:g} = "
                             f"{eps * dmax:.4g} >= 1; use epsilon < {1.0 / dmax:.4g}")
        rho = self.predicted_contraction(eps, grounded)
        if rho >= 1.0:
            raise GraphError(f"unstable gain: contraction factor max|1 - epsilon*lambda| = "
                             f"{rho:.6g} >= 1 for epsilon = {eps:g}")
        return rho
