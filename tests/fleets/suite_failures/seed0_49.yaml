# scenario 49 of seed 0: not reached (sim-time limit): leader 42.80 m from goal, worst slot error 19.83 m (agv6) at t=600.0 s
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
  start: [5.8543, 16.0415, 2.0619]
  goal: [62.6935, 70.889]
- name: agv2
  role: follower
  start: [9.5691, 15.3504, 2.0619]
  slot: [-2.3615, -2.9497]
- name: agv3
  role: follower
  start: [3.6885, 14.7668, 2.0619]
  slot: [-0.1026, 2.5111]
- name: agv4
  role: follower
  start: [4.9351, 13.8242, 2.0619]
  slot: [-1.5217, 1.8563]
- name: agv5
  role: follower
  start: [7.0508, 14.7196, 2.0619]
  slot: [-1.73, -0.4315]
- name: agv6
  role: follower
  start: [8.4388, 17.2191, 2.0619]
  slot: [-0.1806, -2.8343]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv1]
  agv5: [agv4]
  agv6: [agv1]
