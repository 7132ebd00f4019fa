# Circular profile: a 9 m circle centred 3 m above the invert fill (floor chord 6.7 m), as a
# TBM-bored or mined circular section; an Ouster OS1-32 instead of the VLP-16.
seed: 5
tunnel: {profile: circle, width: 9.0, wall_height: 3.0, length: 16.0, overbreak: 0.08, roughness: 0.015}
arches: {first_x: 9.5, spacing: 1.2, count: 4, flange_width: 0.12, depth: 0.12}
sensors:
  lidar: {preset: os1-32}
