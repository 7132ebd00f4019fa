"""Every numeric tolerance the tests use, in one table (units in the names)."""

TOL = {
    "fk_position_m": 1e-6,
    "fk_rotation_rad": 1e-6,
    "jacobian_fd_abs": 1e-5,
    "ik_position_m": 1e-3,
    "ik_axis_rad": 0.1 * 3.141592653589793 / 180,
    "limits_slack": 1e-9,
    "transform_roundtrip": 1e-9,
}
