# random suite, seed 0, #26 (5 in a line, movingai-room, star): the formation stalled for good 17 m from the goal until the 600 s limit (not looked at in a plot); arrives since the safety layer's 'inside' fallback (a run with only that change added reached)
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
  start: [4.8617, 58.9946, 0.762]
  goal: [20.3389, 16.8539]
- name: agv2
  role: follower
  start: [4.1471, 59.7721, 0.762]
  slot: [0.0, 1.0]
- name: agv3
  role: follower
  start: [5.4223, 58.3317, 0.762]
  slot: [0.0, -1.0]
- name: agv4
  role: follower
  start: [3.4466, 60.4003, 0.762]
  slot: [0.0, 2.0]
- name: agv5
  role: follower
  start: [6.2345, 57.5518, 0.762]
  slot: [0.0, -2.0]
graph:
  agv2: [agv1]
  agv3: [agv1]
  agv4: [agv1]
  agv5: [agv1]
