# Six AGVs (a wedge of 1 + 2 + 3) across the warehouse, for the chaos runs (issue 14): not tuned.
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
  start: [5.0, 46.0, -0.5]
  goal: [46.0, 4.0]
- name: agv2
  role: follower
  start: [4.282, 47.19, -0.5]
  slot: [-1.2, 0.7]
- name: agv3
  role: follower
  start: [3.611, 45.961, -0.5]
  slot: [-1.2, -0.7]
- name: agv4
  role: follower
  start: [3.565, 48.379, -0.5]
  slot: [-2.4, 1.4]
- name: agv5
  role: follower
  start: [2.894, 47.151, -0.5]
  slot: [-2.4, 0.0]
- name: agv6
  role: follower
  start: [2.223, 45.922, -0.5]
  slot: [-2.4, -1.4]
graph:
  agv2: [agv1]
  agv3: [agv1]
  agv4: [agv2]
  agv5: [agv2, agv3]
  agv6: [agv3]
