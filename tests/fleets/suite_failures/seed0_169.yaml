# scenario 169 of seed 0 (code of 2026-12-18): not reached (leader arrived at t=107.8 s, followers not in their slots within the settle time): leader 0.25 m from goal, worst slot error 0.42 m (agv6) at t=137.9 s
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
  start: [5.7311, 22.0078, 1.5867]
  goal: [3.8091, 73.6622]
- name: agv2
  role: follower
  start: [7.8389, 22.0101, 1.5867]
  slot: [-0.0312, -2.1076]
- name: agv3
  role: follower
  start: [3.1261, 20.7834, 1.5867]
  slot: [-1.1829, 2.6241]
- name: agv4
  role: follower
  start: [4.2355, 19.1407, 1.5867]
  slot: [-2.843, 1.5409]
- name: agv5
  role: follower
  start: [5.5354, 19.9096, 1.5867]
  slot: [-2.0948, 0.229]
- name: agv6
  role: follower
  start: [7.5023, 19.0796, 1.5867]
  slot: [-2.956, -1.7245]
- name: agv7
  role: follower
  start: [7.035, 20.5868, 1.5867]
  slot: [-1.4416, -1.2812]
- name: agv8
  role: follower
  start: [8.7492, 20.6001, 1.5867]
  slot: [-1.4555, -2.9954]
- name: agv9
  role: follower
  start: [4.1597, 21.9383, 1.5867]
  slot: [-0.0445, 1.5723]
graph:
  agv2: [agv1]
  agv3: [agv1]
  agv4: [agv1]
  agv5: [agv3]
  agv6: [agv5]
  agv7: [agv2]
  agv8: [agv7]
  agv9: [agv1]
