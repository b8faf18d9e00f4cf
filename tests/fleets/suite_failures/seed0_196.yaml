# scenario 196 of seed 0: not reached (leader arrived at t=95.0 s, followers not in their slots within the settle time): leader 0.12 m from goal, worst slot error 0.48 m (agv8) at t=129.8 s
map: movingai-warehouse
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
  start: [6.651, 43.2869, -2.288]
  goal: [3.0999, 12.2227]
- name: agv2
  role: follower
  start: [7.5653, 42.3462, -2.288]
  slot: [0.0, 1.272]
- name: agv3
  role: follower
  start: [5.7197, 44.2232, -2.288]
  slot: [0.0, -1.272]
- name: agv4
  role: follower
  start: [8.4353, 41.5292, -2.288]
  slot: [0.0, 2.544]
- name: agv5
  role: follower
  start: [4.7459, 44.9943, -2.288]
  slot: [0.0, -2.544]
- name: agv6
  role: follower
  start: [9.5142, 40.6568, -2.288]
  slot: [0.0, 3.816]
- name: agv7
  role: follower
  start: [3.598, 45.7638, -2.288]
  slot: [0.0, -3.816]
- name: agv8
  role: follower
  start: [10.4955, 39.9302, -2.288]
  slot: [0.0, 5.088]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv5]
  agv7: [agv6]
  agv8: [agv7]
