# Acceleration and jerk limits of the AMV 4200H boom (velocity limits are in amv4200h.urdf).
# The published sources give none; these are chosen for a hydraulic boom: the proximal
# joints move a 15 m, multi-tonne boom and are slow and soft, the wrist is light and quick.
# Units: revolute joints rad/s^2 and rad/s^3, the prismatic telescope m/s^2 and m/s^3.
robot: amv4200h
units: {acceleration: "rad/s^2 (m/s^2 for prismatic)", jerk: "rad/s^3 (m/s^3 for prismatic)"}
joints:
  slew:
    acceleration: 0.40   # swinging the whole boom sideways: large inertia, valve ramps of ~1 s
    jerk: 1.5            # soft ramps keep the 15 m boom from whipping
  lift:
    acceleration: 0.35   # lifts against gravity with the heaviest cylinder
    jerk: 1.2            # same reason as slew, plus the load on the lift cylinder
  telescope:
    acceleration: 1.0    # moves the inner boom only (no swing of the whole boom): full speed in 0.5 s
    jerk: 5.0            # full acceleration in 0.2 s keeps the axial shock on the inner boom low
  wrist_roll:
    acceleration: 2.0    # light rotary actuator at the boom tip
    jerk: 10.0           # quick but smooth, the nozzle hose follows
  nozzle_tilt:
    acceleration: 2.0    # light rotary actuator carrying only the nozzle
    jerk: 10.0           # same as wrist_roll
