# Issue 11 scenario: two formations whose paths cross at an aisle junction. Formation A (agv1-agv3,
# a wedge) drives east along the aisle at y = 24.5-28; formation B (agv4-agv6, a column) drives south
# through the aisle at x = 20.5; both reach the junction at about the same time
# (with the safety layer off, agv1 and agv4 collide there at t = 20.5 s).
# They hear nothing of each other: only their scans keep them apart.
map: warehouse
planner: {planner: apf-aco, seed: 0, ants: 30, iterations: 50, smooth: true}
control: {epsilon: 0.1, desired_speed: 0.8, turn_slowdown: 0.0}
sim: {mode: lockstep, dt: 0.05, radius: 0.3, hold_until_path: [/agv1/leader_path, /agv4/leader_path]}
agvs:
  - {name: agv1, role: leader, start: [6.0, 26.5, 0.0], goal: [38.5, 24.5]}
  - {name: agv2, role: follower, start: [4.8, 27.3, 0.0], slot: [-1.2, 0.8]}
  - {name: agv3, role: follower, start: [4.8, 25.7, 0.0], slot: [-1.2, -0.8]}
  - {name: agv4, role: leader, start: [20.5, 40.0, -1.5708], goal: [20.5, 5.0]}
  - {name: agv5, role: follower, start: [20.5, 41.2, -1.5708], slot: [-1.2, 0.0]}
  - {name: agv6, role: follower, start: [20.5, 42.4, -1.5708], slot: [-2.4, 0.0]}
graph: {agv2: [agv1], agv3: [agv1, agv2], agv5: [agv4], agv6: [agv5]}
