# scenario 47 of seed 0: not reached (sim-time limit): leader 32.08 m from goal, worst slot error 1.58 m (agv5) at t=600.0 s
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
  start: [36.9595, 58.9165, -1.0847]
  goal: [38.4876, 17.0346]
- name: agv2
  role: follower
  start: [36.0642, 59.4943, -1.0847]
  slot: [-0.866, -0.5]
- name: agv3
  role: follower
  start: [36.9887, 60.0293, -1.0847]
  slot: [-0.866, 0.5]
- name: agv4
  role: follower
  start: [35.1171, 59.9495, -1.0847]
  slot: [-1.7321, -1.0]
- name: agv5
  role: follower
  start: [36.0834, 60.6161, -1.0847]
  slot: [-1.7321, 0.0]
- name: agv6
  role: follower
  start: [37.0064, 60.8265, -1.0847]
  slot: [-1.7321, 1.0]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv3]
