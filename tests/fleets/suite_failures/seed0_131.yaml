# scenario 131 of seed 0: not reached (leader arrived at t=361.0 s, followers not in their slots within the settle time): leader 0.12 m from goal, worst slot error 0.94 m (agv6) at t=393.6 s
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
  start: [13.0758, 51.6082, -2.6271]
  goal: [45.5297, 50.02]
- name: agv2
  role: follower
  start: [12.5908, 52.4075, -2.6271]
  slot: [0.0, -1.0]
- name: agv3
  role: follower
  start: [13.5599, 50.7973, -2.6271]
  slot: [0.0, 1.0]
- name: agv4
  role: follower
  start: [13.3118, 52.9094, -2.6271]
  slot: [-1.0, -1.0]
- name: agv5
  role: follower
  start: [13.8947, 52.1144, -2.6271]
  slot: [-1.0, 0.0]
- name: agv6
  role: follower
  start: [14.3395, 51.3887, -2.6271]
  slot: [-1.0, 1.0]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv5]
