# Issue 11 scenario: a 180 degree turn. A line abreast (slots beside the leader) facing east must end
# 3 m to the north facing west (goal yaw pi): the planned path is the 3 m straight leg, and the whole
# turn happens at the goal, where the two outer slots change sides. (Written as a U-turn round a
# shelf end; the planner found the direct way, so it is a turn at the goal.)
map: warehouse
planner: {planner: apf-aco, seed: 0, ants: 30, iterations: 50, smooth: true}
control: {epsilon: 0.1, desired_speed: 0.8, turn_slowdown: 0.0}
sim: {mode: lockstep, dt: 0.05, radius: 0.3, hold_until_path: /leader_path}
agvs:
  - {name: agv1, role: leader, start: [20.5, 24.5, 0.0], goal: [20.5, 27.5, 3.1416]}
  - {name: agv2, role: follower, start: [20.5, 25.5, 0.0], slot: [0.0, 1.0]}
  - {name: agv3, role: follower, start: [20.5, 23.5, 0.0], slot: [0.0, -1.0]}
graph: {agv2: [agv1], agv3: [agv1]}
