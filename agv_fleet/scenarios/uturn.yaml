# Issue 11 scenario: a 180 degree turn. A line abreast (slots beside the leader) drives east along
# the aisle at y = 24.5, turns round the shelf end at x = 33-34 and comes back west along y = 27.5.
# Slots turned rigidly with the leader's yaw (the paper's Eq. 27) would swing through each other
# here; on the path frame (control.frame: path, the default) each follows the curve.
map: warehouse
planner: {planner: apf-aco, seed: 0, ants: 30, iterations: 50, smooth: true}
control: {epsilon: 0.1, desired_speed: 0.8, turn_slowdown: 0.0}
sim: {mode: lockstep, dt: 0.05, radius: 0.3, hold_until_path: /leader_path}
agvs:
  - {name: agv1, role: leader, start: [20.5, 24.5, 0.0], goal: [20.5, 27.5, 3.1416]}
  - {name: agv2, role: follower, start: [20.5, 25.5, 0.0], slot: [0.0, 1.0]}
  - {name: agv3, role: follower, start: [20.5, 23.5, 0.0], slot: [0.0, -1.0]}
graph: {agv2: [agv1], agv3: [agv1]}
