# the square facing away from the goal, 0.5 m from a shelf: no room to turn round rigidly; it arrives
# since the followers give way when they stall (formation_control.safety) and turn round when asked backwards
# it arrives again since 2026-12-18 (329.5 s offline, 0 collisions; followers stall 2-7 times): from 2026-12-17 to then it did not arrive within 600 s
map: warehouse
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
  start: [26.0, 24.5, 3.1416]
  goal: [47.0, 6.0]
- name: agv2
  role: follower
  start: [26.0, 25.7, 3.1416]
  slot: [0.0, -1.2]
- name: agv3
  role: follower
  start: [27.2, 24.5, 3.1416]
  slot: [-1.2, 0.0]
- name: agv4
  role: follower
  start: [27.2, 25.7, 3.1416]
  slot: [-1.2, -1.2]
