# Frontal: the default scene written out; the boom sweeps the four arches at 9..12 m from the
# right wall over the crown to the left wall. The reference for accuracy tests and the demo.
seed: 1
tunnel: {profile: arch, width: 9.0, wall_height: 3.5, length: 16.0, overbreak: 0.10, roughness: 0.02}
arches: {first_x: 9.0, spacing: 1.0, count: 4, flange_width: 0.15, depth: 0.15}
rig: {base_pose: [0.0, 0.0, 0.0, 0.0]}
sensors: {dust: 0.0}
