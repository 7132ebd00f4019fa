# Dusty: rebound dust hangs in the heading after a spraying pass (sensors.dust 0.7: about
# 6 m optical visibility); colour camera, more LiDAR dropout. Tests robustness of perception.
seed: 3
tunnel: {profile: arch, width: 9.0, wall_height: 3.5, length: 16.0, overbreak: 0.10, roughness: 0.02}
arches: {first_x: 9.0, spacing: 1.0, count: 4}
sensors:
  dust: 0.7
  lidar: {dropout: 0.08, range_noise: 0.04}
  camera: {rgb: true, noise: 0.04}
clutter: {duct: true, pipe: true, cables: true, lamps: true}
