# scenario 74 of seed 0 (code of 2026-12-18): not reached (sim-time limit): leader 25.59 m from goal, worst slot error 9.28 m (agv5) at t=600.0 s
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
  start: [61.0364, 58.9032, -0.4045]
  goal: [35.8698, 52.2531]
- name: agv2
  role: follower
  start: [59.9917, 57.8863, -0.4045]
  slot: [-0.5856, -1.1743]
- name: agv3
  role: follower
  start: [60.0191, 59.1363, -0.4045]
  slot: [-1.0331, -0.1867]
- name: agv4
  role: follower
  start: [61.6921, 60.8325, -0.4045]
  slot: [-0.2666, 2.1359]
- name: agv5
  role: follower
  start: [58.8652, 58.6179, -0.4045]
  slot: [-1.7897, -1.0572]
- name: agv6
  role: follower
  start: [60.4766, 60.4922, -0.4045]
  slot: [-1.1404, 1.3244]
- name: agv7
  role: follower
  start: [60.1607, 57.0021, -0.4045]
  slot: [-0.0639, -2.0946]
- name: agv8
  role: follower
  start: [59.1227, 59.6542, -0.4045]
  slot: [-2.1203, 0.0711]
- name: agv9
  role: follower
  start: [61.2948, 59.9584, -0.4045]
  slot: [-0.1504, 1.0866]
graph:
  agv2: [agv1]
  agv3: [agv1]
  agv4: [agv3]
  agv5: [agv2]
  agv6: [agv1]
  agv7: [agv6]
  agv8: [agv6]
  agv9: [agv8]
