# Person at the wall: the default (frontal) scene with a worker standing at the right wall of
# the second bay and a board on the floor ahead of the carrier. The boom's right-wall pass
# sprays toward him: the spray interlock (planner/interlock.py) must stop it. The safety
# sensors (infrared camera, two 4D radars; docs/safety.md) see both obstacles.
seed: 1
tunnel: {profile: arch, width: 9.0, wall_height: 3.5, length: 16.0, overbreak: 0.10, roughness: 0.02}
arches: {first_x: 9.0, spacing: 1.0, count: 4, flange_width: 0.15, depth: 0.15}
rig: {base_pose: [0.0, 0.0, 0.0, 0.0]}
sensors: {dust: 0.0}
obstacles:
  - {kind: person, position: [10.5, -3.0, 0.0], yaw: 0.0}
  - {kind: board, position: [6.5, 1.5, 0.0], yaw: 0.2}
