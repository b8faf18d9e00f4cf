# scenario 0 of seed 0: not reached (sim-time limit): leader 24.39 m from goal, worst slot error 7.40 m (agv3) at t=600.0 s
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
  start: [44.4968, 41.1187, 0.1719]
  goal: [14.8835, 40.9252]
- name: agv2
  role: follower
  start: [42.1583, 37.7685, 0.1719]
  slot: [-2.8771, -2.9008]
- name: agv3
  role: follower
  start: [43.5212, 43.4629, 0.1719]
  slot: [-0.5602, 2.4765]
- name: agv4
  role: follower
  start: [43.0985, 42.2735, 0.1719]
  slot: [-1.1801, 1.377]
- name: agv5
  role: follower
  start: [44.4629, 38.0846, 0.1719]
  slot: [-0.5524, -2.9836]
- name: agv6
  role: follower
  start: [42.5062, 40.3023, 0.1719]
  slot: [-2.1009, -0.4639]
- name: agv7
  role: follower
  start: [41.713, 41.9842, 0.1719]
  slot: [-2.5947, 1.3289]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv5]
  agv7: [agv6]
