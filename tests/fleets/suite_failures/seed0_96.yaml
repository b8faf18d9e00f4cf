# scenario 96 of seed 0 (code of 2026-12-18): not reached (sim-time limit): leader 1.58 m from goal, worst slot error 6.20 m (agv9) at t=600.0 s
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
  start: [6.2401, 44.2718, 0.0914]
  goal: [18.9513, 21.4697]
- name: agv2
  role: follower
  start: [5.369, 44.9829, 0.0914]
  slot: [-0.7884, 0.7884]
- name: agv3
  role: follower
  start: [5.5254, 43.4059, 0.0914]
  slot: [-0.7884, -0.7884]
- name: agv4
  role: follower
  start: [4.6587, 45.6688, 0.0914]
  slot: [-1.5768, 1.5768]
- name: agv5
  role: follower
  start: [4.8185, 42.5763, 0.0914]
  slot: [-1.5768, -1.5768]
- name: agv6
  role: follower
  start: [3.6075, 46.6016, 0.0914]
  slot: [-2.3653, 2.3653]
- name: agv7
  role: follower
  start: [4.2905, 41.6651, 0.0914]
  slot: [-2.3653, -2.3653]
- name: agv8
  role: follower
  start: [2.7126, 47.2579, 0.0914]
  slot: [-3.1537, 3.1537]
- name: agv9
  role: follower
  start: [3.2866, 40.8955, 0.0914]
  slot: [-3.1537, -3.1537]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv5]
  agv7: [agv6]
  agv8: [agv7]
  agv9: [agv8]
