# scenario 46 of seed 0: not reached (sim-time limit): leader 19.53 m from goal, worst slot error 6.61 m (agv8) at t=600.0 s
map: movingai-warehouse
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
  start: [5.2268, 23.6202, 0.6521]
  goal: [79.1309, 61.212]
- name: agv2
  role: follower
  start: [5.3913, 21.9989, 0.6521]
  slot: [-0.8531, -1.3885]
- name: agv3
  role: follower
  start: [1.9697, 22.9748, 0.6521]
  slot: [-2.9804, 1.4636]
- name: agv4
  role: follower
  start: [5.606, 20.3653, 0.6521]
  slot: [-1.6738, -2.8172]
- name: agv5
  role: follower
  start: [3.7916, 20.9737, 0.6521]
  slot: [-2.7467, -1.2325]
- name: agv6
  role: follower
  start: [3.5624, 25.1849, 0.6521]
  slot: [-0.3733, 2.2537]
- name: agv7
  role: follower
  start: [1.4895, 24.4462, 0.6521]
  slot: [-2.4692, 2.9245]
- name: agv8
  role: follower
  start: [2.8356, 21.9606, 0.6521]
  slot: [-2.9077, 0.132]
- name: agv9
  role: follower
  start: [4.1024, 22.6001, 0.6521]
  slot: [-1.5127, -0.1284]
graph:
  agv2: [agv1]
  agv3: [agv1]
  agv4: [agv1]
  agv5: [agv1]
  agv6: [agv1]
  agv7: [agv1]
  agv8: [agv1]
  agv9: [agv1]
