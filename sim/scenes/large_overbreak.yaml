# Large overbreak: blasting left up to 0.4 m of rock loosened outside the design line, rough
# surface, horseshoe profile; arches at 0.8 m spacing. Tests bay segmentation on deep, uneven bays.
seed: 7
tunnel: {profile: horseshoe, width: 8.0, wall_height: 3.2, length: 16.0, overbreak: 0.40, roughness: 0.05}
arches: {first_x: 9.0, spacing: 0.8, count: 5, flange_width: 0.15, depth: 0.18}
# The carrier stands 0.5 m in, 0.15 m left of the centre line, turned 0.02 rad (1.1 deg).
rig: {base_pose: [0.5, 0.15, 0.0, 0.02]}
