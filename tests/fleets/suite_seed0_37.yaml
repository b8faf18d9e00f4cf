# random suite, seed 0, #37 (6 AGVs, movingai-warehouse, tree): a goal 0.12 m from a shelf was reached by a 25 m leg along the shelf, the leader's offset pushed the column behind it into the shelf and the followers stayed 0.22 m from their slots; arrives since the goal end keeps the clearance and slots move only as far as they keep clear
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
