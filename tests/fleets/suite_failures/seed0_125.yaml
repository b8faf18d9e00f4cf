# scenario 125 of seed 0 (code of 2026-12-18): not reached (sim-time limit): leader 26.39 m from goal, worst slot error 8.23 m (agv3) at t=600.0 s
map: movingai-room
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
  start: [45.0017, 18.8281, 2.5431]
  goal: [28.4646, 40.973]
- name: agv2
  role: follower
  start: [46.5592, 19.3743, 2.5431]
  slot: [-0.9791, -1.3288]
- name: agv3
  role: follower
  start: [46.728, 17.6922, 2.5431]
  slot: [-2.0663, -0.0341]
- name: agv4
  role: follower
  start: [44.6387, 17.8419, 2.5431]
  slot: [-0.2558, 1.0193]
- name: agv5
  role: follower
  start: [45.7169, 17.3184, 2.5431]
  slot: [-1.4415, 0.8444]
- name: agv6
  role: follower
  start: [44.8365, 16.769, 2.5431]
  slot: [-1.0237, 1.7943]
- name: agv7
  role: follower
  start: [45.9244, 18.3809, 2.5431]
  slot: [-1.0143, -0.1503]
- name: agv8
  role: follower
  start: [46.0209, 20.2392, 2.5431]
  slot: [-0.0471, -1.74]
- name: agv9
  role: follower
  start: [43.8189, 17.0768, 2.5431]
  slot: [-0.0095, 2.1133]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv5]
  agv7: [agv6]
  agv8: [agv7]
  agv9: [agv8]
