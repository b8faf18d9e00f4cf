# scenario 194 of seed 0 (code of 2026-12-18): not reached (sim-time limit): leader 5.24 m from goal, worst slot error 10.59 m (agv9) at t=600.0 s
map: movingai-room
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
  start: [45.0091, 18.9362, -0.5267]
  goal: [18.7002, 21.6933]
- name: agv2
  role: follower
  start: [43.3943, 20.2644, -0.5267]
  slot: [-2.0636, 0.3365]
- name: agv3
  role: follower
  start: [42.8792, 19.2604, -0.5267]
  slot: [-2.0042, -0.7904]
- name: agv4
  role: follower
  start: [44.4812, 20.5111, -0.5267]
  slot: [-1.248, 1.0961]
- name: agv5
  role: follower
  start: [44.2846, 18.0767, -0.5267]
  slot: [-0.1943, -1.1072]
- name: agv6
  role: follower
  start: [45.5379, 20.8768, -0.5267]
  slot: [-0.5183, 1.9434]
- name: agv7
  role: follower
  start: [43.8721, 19.1309, -0.5267]
  slot: [-1.0808, -0.4032]
- name: agv8
  role: follower
  start: [43.4952, 17.4095, -0.5267]
  slot: [-0.5414, -2.0808]
- name: agv9
  role: follower
  start: [45.4028, 19.8747, -0.5267]
  slot: [-0.1314, 1.0092]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv5]
  agv7: [agv6]
  agv8: [agv7]
  agv9: [agv8]
