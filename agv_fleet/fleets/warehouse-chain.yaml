# The warehouse demo (warehouse.yaml) with the chain graph agv1 -> agv2 -> agv3:
# agv3 is two hops from the leader and estimates the formation heading from
# agv2's odometry only (formation_control/consensus.py). Used by BENCHMARKS.md.
#
# The paper's AGV case (Liang et al. 2022, Figs. 8-9): one leader and two
# followers cross the 50 m x 50 m warehouse from the top-left to the
# bottom-right corner.
#
# Formation (slots in the leader's body frame, x forward, y left): an
# echelon/wedge behind the leader, agv2 at (-0.9, 0.5), agv3 at (-1.1, -0.7).
# Every AGV starts facing the goal's general direction (yaw -45 deg); then
# the slots sit on the given start positions (within 0.3 m), so the
# followers need no manoeuvre in the cramped start corner while the leader
# waits for its path (a column 2 m behind the leader would lie off the map
# there and made agv2 cross agv3's start).
# The goal (49.5, 0.5) is in the bottom-right corner: a slot must end up and
# left of the leader (dx <= 0.2, dy >= -0.2 in the map). The planned path's
# last leg arrives heading about -37 deg (measured); with these slots both
# followers stay on the map for final headings between about -70 and -30 deg
# (agv3's slot ends at about (48.0, 0.75), agv2's at (48.9, 1.6)).
#
# The planner's clearance comes from the formation (agv_fleet.fleet.clearances);
# the slots lie along the leader's path (control.frame: path), as in
# warehouse.yaml.
#
# Graph: agv2 listens to the leader, agv3 to the leader and agv2 (a_31 =
# a_32 = 1), so both take the formation heading from the leader's yaw. With
# the chain agv1 -> agv2 -> agv3 instead (agv3 two hops from the leader,
# heading from agv2's yaw) the formation is kept too, with larger errors at
# turns: BENCHMARKS.md has both.
#
# The leader slows when a follower lags its slot (formation feedback), so no
# turn_slowdown is needed (0 here; 4 is an option).
map: warehouse
planner: {planner: apf-aco, seed: 0, ants: 30, iterations: 50, smooth: true}
control: {rate_hz: 20.0, epsilon: 0.1, desired_speed: 0.8, k: 0.2, lookahead: 1.0,
          turn_slowdown: 0.0, turn_preview: 3.0,
          max_v: 1.0, max_omega: 1.5, xy_goal_tolerance: 0.25, odom_timeout_s: 0.5}
sim: {mode: lockstep, dt: 0.05, radius: 0.3, max_v: 1.0, min_v: -0.3, max_omega: 1.5,
      max_accel: 1.0, max_alpha: 3.0, cmd_timeout: 0.5, lockstep_timeout: 0.5, wait_for_agents: 20.0,
      hold_until_path: /leader_path}
agvs:
  - {name: agv1, role: leader, start: [1.8, 48.5, -0.785], goal: [49.5, 0.5]}
  - {name: agv2, role: follower, start: [1.5, 49.5, -0.785], slot: [-0.9, 0.5]}
  - {name: agv3, role: follower, start: [0.5, 48.5, -0.785], slot: [-1.1, -0.7]}
graph: {agv2: [agv1], agv3: [agv2]}   # a chain: agv3 takes its heading from agv2
