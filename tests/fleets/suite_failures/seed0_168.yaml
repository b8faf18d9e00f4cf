# scenario 168 of seed 0 (code of 2026-12-18): not reached (leader arrived at t=281.4 s, followers not in their slots within the settle time): leader 0.25 m from goal, worst slot error 0.82 m (agv4) at t=600.0 s
map: warehouse
planner: {planner: apf-aco, seed: 0, ants: 30, iterations: 50, smooth: true}
control: {rate_hz: 20.0, epsilon: 0.1, desired_speed: 0.8, k: 0.2, lookahead: 1.0,
  turn_slowdown: 0.0, turn_preview: 3.0, max_v: 1.0, max_omega: 1.5, xy_goal_tolerance: 0.25,
  odom_timeout_s: 0.5}
sim: {mode: lockstep, dt: 0.05, radius: 0.3, max_v: 1.0, min_v: -0.3, max_omega: 1.5,
  max_accel: 1.0, max_alpha: 3.0, cmd_timeout: 0.5, lockstep_timeout: 0.5, wait_for_agents: 20.0,
  hold_until_path: /leader_path}
agvs:
- name: agv1
  role: leader
  start: [45.3687, 42.2069, 0.5765]
  goal: [9.4777, 14.1483]
- name: agv2
  role: follower
  start: [42.2252, 43.202, 0.5765]
  slot: [-1.9911, 2.4897]
- name: agv3
  role: follower
  start: [46.8533, 39.791, 0.5765]
  slot: [-0.0535, -2.8257]
- name: agv4
  role: follower
  start: [42.9432, 41.5454, 0.5765]
  slot: [-2.5322, 0.8952]
graph:
  agv2: [agv1]
  agv3: [agv1]
  agv4: [agv1]
