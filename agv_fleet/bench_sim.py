"""Benchmark of the kinematic simulator step (``agv-fleet bench sim``).

Times one :func:`agv_sim.kinematics.step` for N = 1, 3, 10, 100, 300 AGVs on
the 50 x 50 warehouse map (``formation_planner/maps/warehouse.yaml``; a
synthetic 50 x 50 shelf map when it cannot be loaded), and, in the same run,
a naive per-AGV Python-loop reference step with the same semantics
(:func:`naive_step`), whose end state is compared with the vectorised one.

The AGVs start on free cells two cells apart, spread over the map, and get
seeded random commands (held for 10 steps each, within the limits), so they
drive, turn, reverse and, over time, collide and stop as in a real run.

Then the range sensor (:func:`agv_sim.scan.scan_ranges`, 100 AGVs x 180
beams, full circle, 8 m, with noise) beside the plain step in the same loop:
every step is timed, then one scan of the new state, on the warehouse map
(1 m cells) and on the same map upsampled to 0.05 m cells (1000 x 1000,
the same geometry, so the same ranges: the largest difference is printed).
Medians over the steps, the ratio scan / step, and the one-off cost of
building each map's :class:`agv_sim.scan.ScanMap`.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from agv_common.angles import wrap_angle
from agv_common.grid import GridMap
from agv_sim.collisions import Collision, CollisionMap, collision_map_for
from agv_sim.kinematics import FleetState, SimConfig, make_state, step
from agv_sim.scan import ScanConfig, ScanMap, scan_ranges

__all__ = ["main", "naive_step", "bench_grid", "start_poses", "upsampled", "bench_scan"]


def _synthetic_grid() -> GridMap:
    rows = []
    for r in range(50):
        if 5 <= r < 45 and r % 6 in (0, 1):
            rows.append("....." + ("@" * 16 + "...." + "@" * 16).ljust(40, ".") + ".....")
        else:
            rows.append("." * 50)
    return GridMap.from_rows(rows)


def bench_grid() -> tuple[GridMap, str]:
    """The 50 x 50 benchmark map and a label saying where it came from."""
    try:
        from formation_planner.maps import load_map, package_map

        return load_map(package_map("warehouse")).grid(), "formation_planner/maps/warehouse.yaml"
    except Exception:  # noqa: BLE001 - fall back to a built-in map for the bench only
        return _synthetic_grid(), "synthetic 50x50 shelf map"


def start_poses(grid: GridMap, n: int, cfg: SimConfig) -> np.ndarray:
    """``n`` collision-free start poses on free cells two cells apart, spread
    evenly over the map (deterministic), shape (n, 3)."""
    iy, ix = np.nonzero(~grid.occupied)
    keep = (ix % 2 == 0) & (iy % 2 == 0)
    ix, iy = ix[keep], iy[keep]
    xy = np.column_stack(grid.cell_to_world(ix, iy))
    wall, edge = collision_map_for(grid, cfg.radius_m).check(xy)
    xy = xy[~(wall | edge)]
    if n > xy.shape[0]:
        raise ValueError(f"map has room for {xy.shape[0]} AGVs two cells apart, asked {n}")
    pick = np.unique(np.round(np.linspace(0, xy.shape[0] - 1, n)).astype(np.int64))
    k = np.arange(n)
    yaw = wrap_angle(k * 2.399963229728653)  # golden angle: varied headings
    return np.column_stack([xy[pick], yaw])


def _commands(rng: np.random.Generator, n_steps: int, n: int, cfg: SimConfig) -> np.ndarray:
    lim = cfg.limits
    hold = 10
    k = -(-n_steps // hold)
    v = rng.uniform(lim.min_v_mps, lim.max_v_mps, size=(k, n))
    w = rng.uniform(-lim.max_omega_radps, lim.max_omega_radps, size=(k, n))
    cmd = np.stack([v, w], axis=-1)
    return np.repeat(cmd, hold, axis=0)[:n_steps]


# ------------------------------------------------------------------ reference
def naive_step(state: FleetState, cmd, cmd_age_s, grid: GridMap | None,
               cfg: SimConfig) -> tuple[FleetState, list[Collision]]:
    """Reference step: the semantics of :func:`agv_sim.kinematics.step` written
    as plain per-AGV Python loops over cells and pairs (``math`` only).
    Used by the benchmark for the speed ratio and by the tests as an oracle."""
    n = state.n_agvs
    lim = cfg.limits
    dt = cfg.dt_s
    r = cfg.radius_m
    t_new = state.t0_s + (state.n_steps + 1) * dt
    ages = [float(cmd_age_s)] * n if np.ndim(cmd_age_s) == 0 else [float(a) for a in cmd_age_s]
    old = [tuple(float(c) for c in p) for p in state.pose]
    new, vels, invalid, timed = [], [], [], []
    for i in range(n):
        cv, cw = float(cmd[i][0]), float(cmd[i][1])
        bad = not (math.isfinite(cv) and math.isfinite(cw))
        late = not (ages[i] <= cfg.cmd_timeout_s)
        invalid.append(bad)
        timed.append(late)
        if bad or late or state.stopped[i]:
            cv, cw = 0.0, 0.0
        tv = min(max(cv, lim.min_v_mps), lim.max_v_mps)
        tw = min(max(cw, -lim.max_omega_radps), lim.max_omega_radps)
        v0, w0 = float(state.vel[i][0]), float(state.vel[i][1])
        dvm, dwm = lim.max_accel_mps2 * dt, lim.max_alpha_radps2 * dt
        v = v0 + min(max(tv - v0, -dvm), dvm)
        w = w0 + min(max(tw - w0, -dwm), dwm)
        if state.stopped[i]:
            v = w = 0.0
        x, y, yaw = old[i]
        if abs(w) < 1e-12:
            nx, ny = x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw)
        else:
            nx = x + v / w * (math.sin(yaw + w * dt) - math.sin(yaw))
            ny = y - v / w * (math.cos(yaw + w * dt) - math.cos(yaw))
        nyaw = yaw + w * dt
        if not -math.pi < nyaw <= math.pi:
            nyaw = math.atan2(math.sin(nyaw), math.cos(nyaw))
        new.append((nx, ny, nyaw))
        vels.append((v, w))
    kind: list[str | None] = [None] * n
    other: list[int | None] = [None] * n
    revert = [False] * n
    if grid is not None:
        res, (x0, x1, y0, y1) = grid.resolution, grid.extent
        for i in range(n):
            if state.stopped[i]:
                continue
            px, py = new[i][0], new[i][1]
            on_edge = not (x0 + r <= px <= x1 - r and y0 + r <= py <= y1 - r)
            on_wall = False
            if x0 <= px < x1 and y0 <= py < y1:  # only cells near the centre can touch
                k = int(math.ceil(r / res))
                ix, iy = int(math.floor((px - x0) / res)), int(math.floor((py - y0) / res))
                for cy in range(max(iy - k, 0), min(iy + k, grid.height - 1) + 1):
                    for cx in range(max(ix - k, 0), min(ix + k, grid.width - 1) + 1):
                        if not grid.occupied[cy, cx]:
                            continue
                        lx, ly = x0 + cx * res, y0 + cy * res
                        dx = max(lx - px, 0.0, px - (lx + res))
                        dy = max(ly - py, 0.0, py - (ly + res))
                        if dx * dx + dy * dy < r * r:
                            on_wall = True
            if on_wall or on_edge:
                kind[i] = "wall" if on_wall else "map_edge"
                revert[i] = True
    while True:
        pos = [old[i] if (revert[i] or state.stopped[i]) else new[i] for i in range(n)]
        flagged = []
        for i in range(n):
            if revert[i] or state.stopped[i]:
                continue
            for j in range(n):
                if j != i and ((pos[i][0] - pos[j][0]) ** 2 + (pos[i][1] - pos[j][1]) ** 2
                               < (2.0 * r) ** 2):
                    flagged.append((i, j))
                    break
        if not flagged:
            break
        for i, j in flagged:
            kind[i], other[i], revert[i] = "agv", j, True
    stopped = [bool(state.stopped[i]) or revert[i] for i in range(n)]
    pose = np.array([old[i] if (revert[i] or state.stopped[i]) else new[i] for i in range(n)],
                    dtype=float).reshape(n, 3)
    vel = np.array([(0.0, 0.0) if stopped[i] else vels[i] for i in range(n)],
                   dtype=float).reshape(n, 2)
    cols = [Collision(t_new, i, other[i], kind[i], float(pose[i, 0]), float(pose[i, 1]))
            for i in range(n) if revert[i]]
    st = FleetState(t_new, pose, vel, np.array(stopped, dtype=bool),
                    np.array(invalid, dtype=bool), np.array(timed, dtype=bool),
                    state.n_steps + 1, state.t0_s)
    return st, cols


# ---------------------------------------------------------------------- bench
def upsampled(grid: GridMap, factor: int) -> GridMap:
    """``grid`` with every cell split into ``factor x factor`` cells (the same
    walls at a finer resolution)."""
    occ = np.repeat(np.repeat(grid.occupied, factor, axis=0), factor, axis=1)
    return GridMap(occ, grid.resolution / factor, grid.origin)


def bench_scan(grid: GridMap, n: int, n_steps: int, scan_cfg: ScanConfig, cfg: SimConfig,
               seed: int, poses_grid: GridMap | None = None) -> dict[str, object]:
    """Time ``n_steps`` steps of ``n`` AGVs on ``grid`` and one scan after each.

    Parameters
    ----------
    grid : GridMap
        The walls of both the step and the scan.
    n : int
        Number of AGVs (every one scans).
    n_steps : int
        Timed steps (each followed by one timed scan).
    scan_cfg : ScanConfig
        The sensor.
    cfg : SimConfig
        The simulator.
    seed : int
        Seed of the commands and of the scan noise.
    poses_grid : GridMap, optional
        Map whose free cells give the start poses (default ``grid``).

    Returns
    -------
    dict
        ``step_s``, ``scan_s`` (arrays of per-call wall seconds),
        ``build_s`` (the ScanMap), ``state`` (the end state),
        ``finite`` (fraction of finite ranges over all scans).
    """
    rng = np.random.default_rng(seed)
    noise = np.random.default_rng(seed + 1)
    t0 = time.perf_counter()
    smap = ScanMap(grid)
    build_s = time.perf_counter() - t0
    cmap = collision_map_for(grid, cfg.radius_m)
    state = make_state(start_poses(poses_grid or grid, n, cfg), check=cmap, cfg=cfg)
    cmds = _commands(rng, n_steps + 10, n, cfg)
    for k in range(10):  # warm-up
        state, _ = step(state, cmds[k], 0.0, cmap, cfg)
        scan_ranges(state.pose, state.pose[:, :2], cfg.radius_m, smap, scan_cfg, rng=noise)
    t_step, t_scan = np.empty(n_steps), np.empty(n_steps)
    n_finite = 0
    for k in range(n_steps):
        t0 = time.perf_counter()
        state, _ = step(state, cmds[10 + k], 0.0, cmap, cfg)
        t1 = time.perf_counter()
        r = scan_ranges(state.pose, state.pose[:, :2], cfg.radius_m, smap, scan_cfg, rng=noise)
        t2 = time.perf_counter()
        t_step[k], t_scan[k] = t1 - t0, t2 - t1
        n_finite += int(np.isfinite(r).sum())
    return {"step_s": t_step, "scan_s": t_scan, "build_s": build_s, "state": state,
            "finite": n_finite / (n_steps * n * scan_cfg.n_beams), "smap": smap}


def _run(step_fn, state: FleetState, cmds: np.ndarray, grid, cfg: SimConfig):
    times = np.empty(cmds.shape[0])
    for k in range(cmds.shape[0]):
        t0 = time.perf_counter()
        state, _ = step_fn(state, cmds[k], 0.0, grid, cfg)
        times[k] = time.perf_counter() - t0
    return state, times


def main(argv: list[str] | None = None) -> int:
    """Print the median and p95 cost of one step per fleet size.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``--steps``, ``--naive-steps``, ``--sizes``,
        ``--seed``); ``sys.argv[1:]`` when None.

    Returns
    -------
    int
        0 on success.
    """
    ap = argparse.ArgumentParser(prog="agv-fleet bench sim", description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400, help="timed steps per size (default 400)")
    ap.add_argument("--naive-steps", type=int, default=40,
                    help="timed steps of the naive reference per size (default 40)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 3, 10, 100, 300])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scan-agvs", type=int, default=100, help="AGVs that scan (default 100)")
    ap.add_argument("--scan-beams", type=int, default=180, help="beams per scan (default 180)")
    ap.add_argument("--scan-steps", type=int, default=200,
                    help="timed step + scan pairs per map (default 200)")
    ap.add_argument("--scan-fine", type=int, default=20,
                    help="upsampling factor of the finer scan map (default 20: 1 m -> 0.05 m cells; 0 = skip)")
    args = ap.parse_args(argv)

    cfg = SimConfig()
    grid, label = bench_grid()
    cmap: CollisionMap = collision_map_for(grid, cfg.radius_m)
    print(f"map: {label} ({grid.width} x {grid.height} cells, {grid.resolution} m); "
          f"dt {cfg.dt_s} s, radius {cfg.radius_m} m, stencil {len(cmap.offsets)} cells")
    print(f"{'N':>5} {'median us':>10} {'p95 us':>9} {'naive med us':>13} {'ratio':>7} "
          f"{'stopped':>8} {'naive==vec':>10} {'state file med us':>17}")
    for n in args.sizes:
        rng = np.random.default_rng(args.seed)
        s0 = make_state(start_poses(grid, n, cfg), check=grid, cfg=cfg)
        cmds = _commands(rng, args.steps, n, cfg)
        _run(step, s0, cmds[:20], cmap, cfg)  # warm-up
        s_vec, t_vec = _run(step, s0, cmds, cmap, cfg)
        k = min(args.naive_steps, args.steps)
        s_nv, t_nv = _run(naive_step, s0, cmds[:k], grid, cfg)
        s_chk, _ = _run(step, s0, cmds[:k], cmap, cfg)
        same = (np.array_equal(s_nv.stopped, s_chk.stopped)
                and np.allclose(s_nv.pose, s_chk.pose, rtol=0, atol=1e-9))
        med, p95 = np.median(t_vec) * 1e6, np.percentile(t_vec, 95) * 1e6
        nmed = np.median(t_nv) * 1e6
        wmed = _state_file_write_us(s_vec, args.steps)
        print(f"{n:>5} {med:>10.1f} {p95:>9.1f} {nmed:>13.1f} {nmed / med:>6.1f}x "
              f"{int(s_vec.stopped.sum()):>4}/{n:<3} {'yes' if same else 'NO':>10} {wmed:>17.1f}")
    print(f"({args.steps} steps per size, naive {min(args.naive_steps, args.steps)}; "
          "'stopped' = AGVs frozen by collisions at the end of the run; 'state file' = the simulator "
          "node's per-step write of its restart state, agv_sim.checkpoint)")
    if args.scan_steps > 0:
        _print_scan_bench(grid, label, cfg, args)
    return 0


def _state_file_write_us(state: FleetState, n_writes: int) -> float:
    """Median microseconds of one :meth:`agv_sim.checkpoint.StateWriter.write`
    of ``state`` (a file in a temporary folder)."""
    import tempfile

    from agv_sim.checkpoint import StateWriter

    n = state.pose.shape[0]
    with tempfile.TemporaryDirectory() as d:
        w = StateWriter(f"{d}/state", [f"agv{i}" for i in range(n)])
        times = []
        for k in range(max(n_writes, 1)):
            t0 = time.perf_counter()
            w.write(state.t_s, k, state.pose, state.vel, state.stopped, 0)
            times.append(time.perf_counter() - t0)
        w.close()
    return float(np.median(times)) * 1e6


def _print_scan_bench(grid: GridMap, label: str, cfg: SimConfig, args: argparse.Namespace) -> None:
    scan_cfg = ScanConfig(n_beams=args.scan_beams)
    n = args.scan_agvs
    print()
    print(f"range sensor: {n} AGVs x {scan_cfg.n_beams} beams, fov 360 deg, range {scan_cfg.range_max_m} m, "
          f"noise {scan_cfg.noise_std_m} m; one step then one scan of the new state, {args.scan_steps} times")
    print(f"{'map':<34} {'step med ms':>11} {'scan med ms':>11} {'scan p95 ms':>11} {'scan/step':>9} "
          f"{'build ms':>9} {'finite':>7}")
    maps = [(f"{label.rsplit('/', 1)[-1]} ({grid.resolution:g} m)", grid)]
    if args.scan_fine > 1:
        fine = upsampled(grid, args.scan_fine)
        maps.append((f"same, upsampled ({fine.resolution:g} m, {fine.width}x{fine.height})", fine))
    runs = []
    for name, g in maps:
        res = bench_scan(g, n, args.scan_steps, scan_cfg, cfg, args.seed, poses_grid=grid)
        runs.append(res)
        step_ms, scan_ms = np.median(res["step_s"]) * 1e3, np.median(res["scan_s"]) * 1e3
        print(f"{name:<34} {step_ms:>11.3f} {scan_ms:>11.3f} {np.percentile(res['scan_s'], 95) * 1e3:>11.3f} "
              f"{scan_ms / step_ms:>8.1f}x {res['build_s'] * 1e3:>9.1f} {res['finite']:>7.3f}")
    if len(runs) == 2:  # the same geometry at two resolutions: the same exact ranges
        exact = ScanConfig(n_beams=args.scan_beams, noise_std_m=0.0)
        st = runs[0]["state"]
        a, b = (scan_ranges(st.pose, st.pose[:, :2], cfg.radius_m, r["smap"], exact) for r in runs)
        fin = np.isfinite(a)
        same = np.array_equal(fin, np.isfinite(b))
        diff = float(np.max(np.abs(a[fin] - b[fin]))) if fin.any() else 0.0
        print(f"(exact ranges of one state on both maps: {'same hits' if same else 'DIFFERENT hits'}, "
              f"largest difference {diff:.1e} m)")


if __name__ == "__main__":
    raise SystemExit(main())
