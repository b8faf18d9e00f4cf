# scenario 37 of seed 0: not reached (leader arrived at t=148.5 s, followers not in their slots within the settle time): leader 0.25 m from goal, worst slot error 0.22 m (agv4) at t=179.8 s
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
  start: [6.6738, 66.4828, 0.2059]
  goal: [56.9331, 59.8806]
- name: agv2
  role: follower
  start: [5.1828, 65.3259, 0.2059]
  slot: [-1.696, -0.8277]
- name: agv3
  role: follower
  start: [5.085, 66.5469, 0.2059]
  slot: [-1.5422, 0.3875]
- name: agv4
  role: follower
  start: [4.7405, 68.777, 0.2059]
  slot: [-1.4235, 2.6409]
- name: agv5
  role: follower
  start: [6.1045, 63.8956, 0.2059]
  slot: [-1.0862, -2.4162]
- name: agv6
  role: follower
  start: [4.3523, 63.7619, 0.2059]
  slot: [-2.8287, -2.1889]
graph:
  agv2: [agv1]
  agv3: [agv1]
  agv4: [agv2]
  agv5: [agv1]
  agv6: [agv5]
