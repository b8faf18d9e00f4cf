# scenario 56 of seed 0: not reached (sim-time limit): leader 2.76 m from goal, worst slot error 0.03 m (agv7) at t=600.0 s
map: movingai-room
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
  start: [29.2274, 35.0731, 1.3024]
  goal: [13.9931, 59.0317]
- name: agv2
  role: follower
  start: [28.2317, 33.9962, 1.3024]
  slot: [-1.3024, 0.6744]
- name: agv3
  role: follower
  start: [28.0235, 34.9806, 1.3024]
  slot: [-0.4085, 1.1362]
- name: agv4
  role: follower
  start: [30.4602, 33.9664, 1.3024]
  slot: [-0.7402, -1.4822]
- name: agv5
  role: follower
  start: [29.062, 33.4303, 1.3024]
  slot: [-1.6279, -0.2762]
- name: agv6
  role: follower
  start: [27.2551, 34.3081, 1.3024]
  slot: [-1.2607, 1.6988]
- name: agv7
  role: follower
  start: [27.1398, 35.4605, 1.3024]
  slot: [-0.1802, 2.1156]
graph:
  agv2: [agv1]
  agv3: [agv1]
  agv4: [agv2]
  agv5: [agv1]
  agv6: [agv2]
  agv7: [agv4]
