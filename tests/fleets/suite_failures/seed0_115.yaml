# scenario 115 of seed 0: not reached (leader arrived at t=99.7 s, followers not in their slots within the settle time): leader 0.12 m from goal, worst slot error 0.59 m (agv9) at t=132.4 s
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
  start: [7.7189, 27.5418, 0.6161]
  goal: [3.8455, 61.6832]
- name: agv2
  role: follower
  start: [7.1213, 26.2427, 0.6161]
  slot: [-1.2384, -0.715]
- name: agv3
  role: follower
  start: [6.295, 27.4098, 0.6161]
  slot: [-1.2384, 0.715]
- name: agv4
  role: follower
  start: [6.5237, 24.9436, 0.6161]
  slot: [-2.4768, -1.43]
- name: agv5
  role: follower
  start: [5.6974, 26.1107, 0.6161]
  slot: [-2.4768, 0.0]
- name: agv6
  role: follower
  start: [4.8711, 27.2778, 0.6161]
  slot: [-2.4768, 1.43]
- name: agv7
  role: follower
  start: [5.9262, 23.6444, 0.6161]
  slot: [-3.7152, -2.145]
- name: agv8
  role: follower
  start: [5.0999, 24.8115, 0.6161]
  slot: [-3.7152, -0.715]
- name: agv9
  role: follower
  start: [4.2736, 25.9786, 0.6161]
  slot: [-3.7152, 0.715]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv5]
  agv7: [agv6]
  agv8: [agv7]
  agv9: [agv8]
