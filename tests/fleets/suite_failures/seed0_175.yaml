# scenario 175 of seed 0 (code of 2026-12-18): not reached (sim-time limit): leader 31.42 m from goal, worst slot error 5.07 m (agv4) at t=600.0 s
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
  start: [8.3651, 58.9792, 1.7474]
  goal: [74.0489, 17.0877]
- name: agv2
  role: follower
  start: [11.3498, 56.8011, 1.7474]
  slot: [-2.6753, -2.5569]
- name: agv3
  role: follower
  start: [7.7186, 56.1684, 1.7474]
  slot: [-2.5847, 1.0496]
- name: agv4
  role: follower
  start: [5.8258, 57.9593, 1.7474]
  slot: [-0.7457, 2.693]
- name: agv5
  role: follower
  start: [10.2382, 58.322, 1.7474]
  slot: [-0.9472, -1.7219]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
