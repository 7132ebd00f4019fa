# Inclined camera: the operator looks ahead and up along the tunnel instead of square at the
# wall, so arches appear as converging curves and the face is in view. Poses from placo IK:
# nozzle at x = 9.0 / 9.5 m aimed 45 deg ahead (right shoulder, crown, left shoulder).
seed: 2
tunnel: {profile: arch, width: 9.0, wall_height: 3.5, length: 16.0, overbreak: 0.12, roughness: 0.02}
arches: {first_x: 9.0, spacing: 1.0, count: 4}
rig:
  base_pose: [0.0, 0.0, 0.0, 0.0]
  scan_joints:
    - [-0.0882, 0.0383, 7.0694, -1.8479, 0.7115]
    - [-0.0014, 0.0861, 7.0630, 3.1401, 0.6993]
    - [0.0875, 0.0409, 7.0703, 1.8448, 0.7116]
    - [-0.2772, 0.1376, 7.3398, 1.1287, -0.5324]
    - [0.0011, 0.2673, 7.3272, 0.0013, -0.6087]
    - [0.2781, 0.1358, 7.3391, -1.1254, -0.5323]
calibration: {boards: 4}
