# scenario 33 of seed 0: not reached (leader arrived at t=214.8 s, followers not in their slots within the settle time): leader 0.25 m from goal, worst slot error 2.11 m (agv6) at t=245.1 s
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
  start: [31.1707, 4.1872, 1.5448]
  goal: [25.7177, 43.9274]
- name: agv2
  role: follower
  start: [30.6471, 2.7281, 1.5448]
  slot: [-1.4722, 0.4855]
- name: agv3
  role: follower
  start: [28.6398, 3.1039, 1.5448]
  slot: [-1.1486, 2.5019]
- name: agv4
  role: follower
  start: [31.6338, 1.5489, 1.5448]
  slot: [-2.6253, -0.5315]
- name: agv5
  role: follower
  start: [32.9911, 1.7636, 1.5448]
  slot: [-2.3755, -1.8827]
- name: agv6
  role: follower
  start: [32.0515, 2.9379, 1.5448]
  slot: [-1.226, -0.9129]
graph:
  agv2: [agv1]
  agv3: [agv2]
  agv4: [agv3]
  agv5: [agv4]
  agv6: [agv5]
