# a column of four on a chain graph, starting facing away from the path; before issue 10: two followers collided at the start
map: warehouse
planner: {planner: apf-aco, seed: 0, ants: 30, iterations: 50, smooth: true}
control: {rate_hz: 20.0, epsilon: 0.1, desired_speed: 0.8, k: 0.2, lookahead: 1.0,
  turn_slowdown: 4.0, turn_preview: 3.0, max_v: 1.0, max_omega: 1.5, xy_goal_tolerance: 0.25,
  odom_timeout_s: 0.5}
sim: {mode: lockstep, dt: 0.05, radius: 0.3, max_v: 1.0, min_v: -0.3, max_omega: 1.5,
  max_accel: 1.0, max_alpha: 3.0, cmd_timeout: 0.5, lockstep_timeout: 0.5, wait_for_agents: 20.0,
  hold_until_path: /leader_path}
agvs:
- name: agv1
  role: leader
  start: [45.0, 45.0, 3.1416]
  goal: [4.2, 12.3]
- name: agv2
  role: follower
  start: [46.2, 45.0, 3.1416]
  slot: [-1.2, 0.0]
- name: agv3
  role: follower
  start: [47.4, 45.0, 3.1416]
  slot: [-2.4, 0.0]
- name: agv4
  role: follower
  start: [48.6, 45.0, 3.1416]
  slot: [-3.6, 0.0]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
