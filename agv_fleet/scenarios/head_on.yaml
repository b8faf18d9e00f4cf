# Issue 11 scenario: two formations meet head-on in one aisle (x = 42..47, between the shelves at
# x = 40-41 and 47-49): formation A drives south down it, formation B north up it. The planner plans
# each alone (neither path knows the other formation); the scans and the stalled leaders' re-plans
# must get them past each other.
map: warehouse
planner: {planner: apf-aco, seed: 0, ants: 30, iterations: 50, smooth: true}
control: {epsilon: 0.1, desired_speed: 0.8, turn_slowdown: 0.0}
sim: {mode: lockstep, dt: 0.05, radius: 0.3, hold_until_path: [/agv1/leader_path, /agv4/leader_path]}
agvs:
  - {name: agv1, role: leader, start: [44.5, 40.0, -1.5708], goal: [44.5, 6.0]}
  - {name: agv2, role: follower, start: [44.5, 41.2, -1.5708], slot: [-1.2, 0.0]}
  - {name: agv4, role: leader, start: [44.5, 6.0, 1.5708], goal: [44.5, 40.0]}
  - {name: agv5, role: follower, start: [44.5, 4.8, 1.5708], slot: [-1.2, 0.0]}
graph: {agv2: [agv1], agv5: [agv4]}
