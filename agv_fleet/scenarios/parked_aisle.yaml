# Issue 11 scenario: a column of three down the 5 m corridor at x = 42..47; a parked AGV the map
# does not show stands in its way (the planner cannot see it; only the scans do).
map: warehouse
planner: {planner: apf-aco, seed: 0, ants: 30, iterations: 50, smooth: true}
control: {rate_hz: 20.0, epsilon: 0.1, desired_speed: 0.8, k: 0.2, lookahead: 1.0, turn_slowdown: 0.0,
          max_v: 1.0, max_omega: 1.5, xy_goal_tolerance: 0.25, odom_timeout_s: 0.5}
sim: {mode: lockstep, dt: 0.05, radius: 0.3, max_v: 1.0, min_v: -0.3, max_omega: 1.5, max_accel: 1.0,
      max_alpha: 3.0, cmd_timeout: 0.5, lockstep_timeout: 0.5, wait_for_agents: 20.0, hold_until_path: /leader_path}
agvs:
  - {name: agv1, role: leader, start: [44.5, 44.0, -1.5708], goal: [44.5, 10.0]}
  - {name: agv2, role: follower, start: [44.5, 45.2, -1.5708], slot: [-1.2, 0.0]}
  - {name: agv3, role: follower, start: [44.5, 46.4, -1.5708], slot: [-2.4, 0.0]}
  - {name: box1, role: parked, start: [44.5, 27.0, 0.0]}
graph: {agv2: [agv1], agv3: [agv2]}
