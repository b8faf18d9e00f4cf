# scenario 4 of seed 0: not reached (sim-time limit): leader 38.78 m from goal, worst slot error 20.03 m (agv5) at t=600.0 s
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
  start: [6.9333, 47.824, -0.3948]
  goal: [76.5664, 46.9735]
- name: agv2
  role: follower
  start: [6.0102, 48.2086, -0.3948]
  slot: [-1.0, 0.0]
- name: agv3
  role: follower
  start: [5.0871, 48.5932, -0.3948]
  slot: [-2.0, 0.0]
- name: agv4
  role: follower
  start: [4.164, 48.9778, -0.3948]
  slot: [-3.0, 0.0]
- name: agv5
  role: follower
  start: [3.2409, 49.3624, -0.3948]
  slot: [-4.0, 0.0]
- name: agv6
  role: follower
  start: [2.3179, 49.7469, -0.3948]
  slot: [-5.0, 0.0]
- name: agv7
  role: follower
  start: [1.3948, 50.1315, -0.3948]
  slot: [-6.0, 0.0]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv3]
  agv6: [agv3]
  agv7: [agv6]
