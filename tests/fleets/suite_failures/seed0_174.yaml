# scenario 174 of seed 0 (code of 2026-12-18): not reached (leader arrived at t=122.8 s, followers not in their slots within the settle time): leader 0.26 m from goal, worst slot error 0.10 m (agv5) at t=157.1 s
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
  start: [21.4408, 19.5754, -1.7231]
  goal: [7.0373, 38.8165]
- name: agv2
  role: follower
  start: [22.5493, 19.5182, -1.7231]
  slot: [0.0, 1.029]
- name: agv3
  role: follower
  start: [20.3697, 19.6352, -1.7231]
  slot: [0.0, -1.029]
- name: agv4
  role: follower
  start: [23.4598, 19.4116, -1.7231]
  slot: [0.0, 2.058]
- name: agv5
  role: follower
  start: [19.2707, 19.8544, -1.7231]
  slot: [0.0, -2.058]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
