"""Formation benchmark: the paper's Figs. 6 and 7 with unicycle AGVs, and
static consensus against the spectral prediction (``agv-fleet bench formation``).

Scenarios (paper units read as metres, the paper's speed u_1d = 1.5 as m/s):

* ``fig6``: one leader, one follower with slot (-20, -30) in the leader's
  frame. Leader route (0, 0) -> (200, 0) -> (200, 200): a 90 degree left
  turn (the follower on the outside). Leader starts at (0, 0), yaw 0; the
  follower starts off its slot at (-40, -50), yaw 0.
* ``fig7``: leader (80, 50), followers F1 (0, 100) and F2 (0, 0), all yaw 0;
  desired triangle of side 100 with the leader at the front apex (slots
  (-50 sqrt 3, +-50)); leader route (80, 50) -> (300, 500) -> (600, 50),
  k = 0.2. Graph: F1 and F2 listen to the leader and to each other.

Both drive unicycle AGVs with :func:`agv_sim.kinematics.step` at dt = 0.05 s
through the same calls a ROS node makes (:func:`leader_command`,
:func:`follower_command`, :func:`unicycle_command`). Because the formation
is tens of metres wide, the limits are scaled with it: followers may drive
at ``2 u_1d`` = 3 m/s (yaw rate 1.5 rad/s, 3 rad/s^2 and 0.5 m/s^2 as
a real AGV), and the leader's yaw rate is capped at
``0.8 (3 - 1.5) / r_max`` rad/s, r_max the farthest slot, so the outermost
follower can keep up with a rotating formation (0.033 rad/s for Fig. 6,
0.012 rad/s for Fig. 7). The AGV disc radius is 1 m (the simulator's
no-tunnelling rule needs radius >= 2 v_max dt) and the look-ahead point of
the unicycle conversion sits 1 m ahead of the axle.

Metrics (follower error = distance of a follower from its slot around the
leader's actual pose and yaw, the max over followers at each step):
settling time to 2 % of the formation size (largest slot distance) =
the time after which the error stays inside the band until the leader
reaches the first turn; turn windows = the leader within (look-ahead +
formation size) of a path corner; RMS error on straight legs = over the
settled samples outside turn windows until the leader is done; peak
error at turns = max inside turn windows.

* ``consensus``: static consensus (point model, Eq. 26-27 exactly) on a
  6-robot bidirectional ring (leader-follower and leaderless) and a 6-robot
  directed chain; the measured per-step contraction of the disagreement
  (geometric mean ratio over the steps where it falls from 1e-4 to 1e-10 of
  its start) against :meth:`CommGraph.predicted_contraction` (target 5 %).
  Ring: epsilon 0.3. Chain: epsilon 0.1, because its follower block is one
  defective Jordan block (eigenvalue 1, size 5): the per-step ratio exceeds
  the spectral radius by a factor ``(k + 1) / (k - 3)`` at step k, so the
  match needs many steps in the window (with epsilon 0.3 the window is only
  ~50 steps long and the measured factor is ~7 % high).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agv_common.limits import AgvLimits
from agv_sim.kinematics import SimConfig, make_state, step
from formation_control.consensus import (
    FollowerGains,
    LeaderGains,
    consensus_displacements,
    follower_command,
    formation_error,
    leader_command,
)
from formation_control.graph import CommGraph, bidirectional
from formation_control.unicycle import UnicycleGains, unicycle_command

DT_S = 0.05


@dataclass
class Scenario:
    """One leader-follower run."""

    name: str
    names: tuple[str, ...]
    edges: tuple[tuple[str, str], ...]
    slots: np.ndarray  # (N, 2) leader frame, names order, leader first
    start: np.ndarray  # (N, 3)
    path: np.ndarray  # (K, 2)
    leader_gains: LeaderGains
    t_max_s: float


def _scenarios() -> list[Scenario]:
    s3 = 50.0 * np.sqrt(3.0)
    return [
        Scenario("fig6", ("L", "F"), (("F", "L"),),
                 np.array([[0.0, 0.0], [-20.0, -30.0]]),
                 np.array([[0.0, 0.0, 0.0], [-40.0, -50.0, 0.0]]),
                 np.array([[0.0, 0.0], [200.0, 0.0], [200.0, 200.0]]),
                 LeaderGains(desired_speed_mps=1.5, speed_gain_per_m=0.2, lookahead_m=10.0,
                             xy_goal_tolerance=0.25),
                 500.0),
        Scenario("fig7", ("L", "F1", "F2"),
                 (("F1", "L"), ("F2", "L"), ("F1", "F2"), ("F2", "F1")),
                 np.array([[0.0, 0.0], [-s3, 50.0], [-s3, -50.0]]),
                 np.array([[80.0, 50.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 0.0]]),
                 np.array([[80.0, 50.0], [300.0, 500.0], [600.0, 50.0]]),
                 LeaderGains(desired_speed_mps=1.5, speed_gain_per_m=0.2, lookahead_m=10.0,
                             xy_goal_tolerance=0.25),
                 1200.0),
    ]


def _corners(path: np.ndarray, min_turn_rad: float = np.radians(10.0)) -> np.ndarray:
    d = np.diff(path, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(h))))
    return path[1:-1][turn > min_turn_rad]


def run_scenario(sc: Scenario, follower_gains: FollowerGains | None = None) -> dict:
    """Simulate one scenario; returns time series and metrics."""
    # Eq. 27 as written (the sum over neighbours, not normalised by the in-degree)
    fg = FollowerGains(epsilon=0.05, normalized=False) if follower_gains is None else follower_gains
    graph = CommGraph(sc.names, sc.edges, sc.names[0])
    graph.check_gain(fg.epsilon)
    n = graph.n
    ug = UnicycleGains(mode="lookahead", lookahead_b_m=1.0)
    u1d = sc.leader_gains.desired_speed_mps
    r_max = float(np.max(np.hypot(sc.slots[:, 0], sc.slots[:, 1])))
    size = float(np.max(np.hypot(*(sc.slots[:, None, :] - sc.slots[None, :, :]).T)))
    f_lim = AgvLimits(max_v_mps=2.0 * u1d, min_v_mps=-0.5, max_omega_radps=1.5,
                      max_accel_mps2=0.5, max_alpha_radps2=3.0)
    l_lim = AgvLimits(max_v_mps=u1d, min_v_mps=0.0,
                      max_omega_radps=0.8 * (f_lim.max_v_mps - u1d) / r_max,
                      max_accel_mps2=0.5, max_alpha_radps2=1.0)
    cfg = SimConfig(dt_s=DT_S, radius_m=1.0, cmd_timeout_s=np.inf, limits=f_lim)
    state = make_state(sc.start)
    nb = {f: [graph.index[j] for j in graph.neighbours(f)] for f in graph.followers}
    hw = {f: graph.heading_weights(f) for f in graph.followers}
    progress, done_t = 0, None
    steps = int(round(sc.t_max_s / DT_S))
    t = np.zeros(steps + 1)
    poses = np.zeros((steps + 1, n, 3))
    poses[0] = state.pose
    cmd = np.zeros((n, 2))
    for k in range(steps):
        odom = np.column_stack([state.pose, state.vel])  # (N, 5) what odometry carries
        lc = leader_command(odom[0, :2], sc.path, progress, sc.leader_gains)
        progress = lc.progress_index
        if lc.done and done_t is None:
            done_t = state.t_s
        cmd[0] = unicycle_command(lc.velocity, odom[0, 2], odom[0, 3:5], DT_S, l_lim, ug)
        for f in graph.followers:
            i = graph.index[f]
            j = nb[f]
            fc = follower_command(odom[i, :2], sc.slots[i], odom[j], sc.slots[j], fg, DT_S,
                                  heading_weights=hw[f])
            cmd[i] = unicycle_command(fc.velocity, odom[i, 2], odom[i, 3:5], DT_S, f_lim, ug)
        state, coll = step(state, cmd, 0.0, None, cfg)
        if coll:
            raise RuntimeError(f"{sc.name}: collision {coll[0]}")
        t[k + 1] = state.t_s
        poses[k + 1] = state.pose
        if done_t is not None and state.t_s > done_t + 60.0:
            t, poses = t[:k + 2], poses[:k + 2]
            break
    err = np.stack([np.hypot(*formation_error(p[0], p[:, :2], sc.slots)[1:].T) for p in poses])
    worst = err.max(axis=1)
    corners = _corners(sc.path)
    win = sc.leader_gains.lookahead_m + size
    in_turn = np.zeros(t.size, dtype=bool)
    for c in corners:
        in_turn |= np.hypot(*(poses[:, 0, :2] - c).T) < win
    tol = 0.02 * size
    first_turn = int(np.argmax(in_turn)) if in_turn.any() else t.size
    outside = np.flatnonzero(worst[:first_turn] > tol)
    settle_idx = int(outside[-1]) + 1 if outside.size else 0
    settled = settle_idx < first_turn
    end_idx = t.size if done_t is None else int(np.searchsorted(t, done_t)) + 1
    mask = np.zeros(t.size, dtype=bool)
    mask[settle_idx:end_idx] = True
    straight = mask & ~in_turn
    rms = float(np.sqrt(np.mean(err[straight] ** 2))) if straight.any() else float("nan")
    peak = float(worst[in_turn].max()) if in_turn.any() else float("nan")
    return {
        "name": sc.name, "t": t, "poses": poses, "err": err, "in_turn": in_turn,
        "path": sc.path, "slots": sc.slots, "names": sc.names,
        "formation_size_m": size, "band_m": tol,
        "settling_time_s": float(t[settle_idx]) if settled else float("nan"),
        "rms_straight_m": rms, "peak_turn_m": peak,
        "final_error_m": float(worst[-1]),
        "leader_done_s": float("nan") if done_t is None else float(done_t),
        "leader_max_omega_radps": l_lim.max_omega_radps,
    }


def _disagreement(graph: CommGraph, x: np.ndarray, slots: np.ndarray, grounded: bool):
    e = x - slots
    if grounded:
        return (e - e[graph.leader_index])[graph.follower_indices]
    # leaderless: distance from the consensus value w^T e (w: left null vector of L)
    vals, vecs = np.linalg.eig(graph.laplacian.T)
    w = np.real(vecs[:, int(np.argmin(np.abs(vals)))])
    w = w / w.sum()
    return e - w @ e


def run_consensus(name: str, graph: CommGraph, epsilon: float, grounded: bool,
                  rng: np.random.Generator, max_steps: int = 5000) -> dict:
    """Static consensus with the point model; measured vs predicted contraction."""
    n = graph.n
    ang = 2.0 * np.pi * np.arange(n) / n
    slots = 5.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    slots -= slots[graph.leader_index]
    x = slots + rng.normal(scale=10.0, size=(n, 2))
    x[graph.leader_index] = slots[graph.leader_index]
    norms = [float(np.linalg.norm(_disagreement(graph, x, slots, grounded)))]
    for _ in range(max_steps):
        x = x + consensus_displacements(graph, x, slots, 0.0, epsilon, grounded)  # Eq. 26
        norms.append(float(np.linalg.norm(_disagreement(graph, x, slots, grounded))))
        if norms[-1] < 1e-11 * norms[0]:
            break
    nr = np.asarray(norms)
    k0 = int(np.argmax(nr < 1e-4 * nr[0]))
    k1 = int(np.argmax(nr < 1e-10 * nr[0]))
    measured = float((nr[k1] / nr[k0]) ** (1.0 / (k1 - k0)))
    predicted = graph.predicted_contraction(epsilon, grounded)
    return {"name": name, "norms": nr, "measured": measured, "predicted": predicted,
            "rel_diff": abs(measured - predicted) / predicted, "window": (k0, k1),
            "epsilon": epsilon, "grounded": grounded}


def _plots(out: Path, runs: list[dict], cons: list[dict]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for r in runs:
        fig, ax = plt.subplots(figsize=(6, 6))
        ax.plot(r["path"][:, 0], r["path"][:, 1], "k--", lw=0.8, label="leader path")
        for i, nm in enumerate(r["names"]):
            ax.plot(r["poses"][:, i, 0], r["poses"][:, i, 1], label=nm)
        for k in np.linspace(0, r["t"].size - 1, 8).astype(int):
            tri = r["poses"][k, :, :2]
            ax.plot(*np.vstack([tri, tri[:1]]).T, color="0.6", lw=0.6)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{r['name']}: trajectories (grey: formation snapshots)")
        ax.legend()
        p = out / f"{r['name']}_trajectories.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        files.append(p)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for i, nm in enumerate(r["names"][1:]):
            ax.plot(r["t"], r["err"][:, i], label=nm)
        ax.axhline(r["band_m"], color="k", ls=":", label="2 % band")
        ax.fill_between(r["t"], 0, 1, where=r["in_turn"], color="orange", alpha=0.2,
                        transform=ax.get_xaxis_transform(), label="turn window")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("slot error [m]")
        ax.set_title(f"{r['name']}: formation error")
        ax.legend()
        fig.tight_layout()
        p = out / f"{r['name']}_error.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        files.append(p)
    fig, ax = plt.subplots(figsize=(7, 4))
    for c in cons:
        k = np.arange(c["norms"].size)
        ax.semilogy(k, c["norms"], label=f"{c['name']} measured")
        ax.semilogy(k, c["norms"][0] * c["predicted"] ** k, ls=":", label=f"{c['name']} rho^k")
    ax.set_xlabel("step k")
    ax.set_ylabel("|disagreement|")
    ax.legend(fontsize=7)
    ax.set_title("static consensus: measured vs predicted contraction")
    fig.tight_layout()
    p = out / "consensus_contraction.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    files.append(p)
    return files


def main(argv: list[str] | None = None) -> int:
    """Run the formation benchmark; returns 0 when the consensus checks pass."""
    ap = argparse.ArgumentParser(prog="agv-fleet bench formation", description=__doc__.split(
        "\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench/formation"),
                    help="directory for PNGs and summary.json (default out/bench/formation)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the consensus start states")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)

    runs = [run_scenario(sc) for sc in _scenarios()]
    print("scenario  size_m  settle_s(2%)  rms_straight_m  peak_turn_m  final_m  leader_done_s")
    for r in runs:
        print(f"{r['name']:8s} {r['formation_size_m']:7.2f} {r['settling_time_s']:12.1f} "
              f"{r['rms_straight_m']:15.4f} {r['peak_turn_m']:12.3f} {r['final_error_m']:8.4f} "
              f"{r['leader_done_s']:13.1f}")

    ring = [f"r{k}" for k in range(6)]
    ring_g = CommGraph(tuple(ring), bidirectional(zip(ring, ring[1:] + ring[:1], strict=True)),
                       "r0")
    chain_g = CommGraph(tuple(ring), tuple(zip(ring[1:], ring[:-1], strict=True)), "r0")
    cons = [
        run_consensus("ring6 leader-follower", ring_g, 0.3, True, rng),
        run_consensus("ring6 leaderless", ring_g, 0.3, False, rng),
        run_consensus("chain6 directed", chain_g, 0.1, True, rng),
    ]
    ok = True
    print("consensus               eps   predicted  measured  rel_diff  window")
    for c in cons:
        good = c["rel_diff"] < 0.05
        ok &= good
        print(f"{c['name']:22s} {c['epsilon']:4.2f} {c['predicted']:10.5f} {c['measured']:9.5f} "
              f"{100 * c['rel_diff']:7.2f}%  steps {c['window'][0]}-{c['window'][1]}"
              f"{'' if good else '  FAIL (> 5 %)'}")
    summary = {
        "formation": [{k: v for k, v in r.items() if not isinstance(v, np.ndarray)
                       and k not in ("names",)} for r in runs],
        "consensus": [{k: v for k, v in c.items() if k != "norms"} for c in cons],
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    if not args.no_plots:
        for p in _plots(args.out, runs, cons):
            print(f"wrote {p}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
