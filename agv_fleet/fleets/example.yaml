# The paper's AGV case (Figs. 8-9): three AGVs cross the 50 x 50 m warehouse
# from the top-left corner to the bottom-right one in formation.
# Format: see agv_fleet/fleet.py. Run with: agv-fleet up agv_fleet/fleets/example.yaml
map: warehouse                  # shipped map name, or a path relative to this file
planner:
  planner: apf-aco
  seed: 0
  ants: 30
  iterations: 50
  smooth: true
  inflation_radius: 1.6         # formation footprint (1.3 m) + AGV radius (0.3 m)
control:
  epsilon: 0.05                 # consensus gain per step (stable: epsilon * max in-degree 2 < 1)
sim:
  mode: lockstep
  dt: 0.05
  radius: 0.3
agvs:
  # slots are in the leader's body frame; the starts put every follower in its slot
  - {name: agv1, role: leader, start: [1.8, 48.5, 0.0], goal: [49.5, 0.5]}
  - {name: agv2, role: follower, start: [1.5, 49.5, 0.0], slot: [-0.3, 1.0]}
  - {name: agv3, role: follower, start: [0.5, 48.5, 0.0], slot: [-1.3, 0.0]}
graph:                          # receiver: [senders it listens to]
  agv2: [agv1]
  agv3: [agv1, agv2]
