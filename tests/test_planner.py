"""The spray planner: raster order, speeds, limits, geometry, unreachable parts, properties."""

import math
from pathlib import Path

import numpy as np
import pytest

from kinematics import BadInput, SprayplanError
from planner import SprayParams, area_from_surface, fit_surface, plan_areas, raster_passes, verify
from planner.raster import _SEAM_STRIP_SHARE
from planner.timing import PassSegment, pass_segment
from tests.planner_data import synth_bay


@pytest.fixture(scope="module")
def bay():
    return synth_bay(10.075, 10.925)


@pytest.fixture(scope="module")
def planned(boom, bay):
    return plan_areas([bay], boom, SprayParams())


def test_surface_fit_recovers_profile_length(bay):
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    # design line 2 * 3.5 + pi * 4.5 = 21.14 m; the rock lies 2-8 cm outside it
    assert 21.0 < surf.profile_length < 21.7
    assert np.allclose(surf.axis, [1, 0, 0], atol=1e-9)
    top = surf.points[np.argmin(np.abs(surf.s_of_point - surf.s_apex))]
    assert top[2] > 7.9  # the apex is the crown top


def test_a_strip_of_floor_at_a_foot_does_not_carry_the_profile_under_the_floor(bay):
    """Perception lets in a strip of floor beside a wall's foot. The lining ends where the wall
    does: until the fifteenth session every point beyond the cut corner extended the profile
    along the wall's line, 0.4 m under the floor for a 0.4 m strip, and the comb sprayed it
    (large_overbreak's first bays: 2.4 % of the area planned on phantom wall)."""
    import dataclasses

    base = fit_surface(bay.points, bay.normals, bay.arch_planes)
    rng = np.random.default_rng(5)
    n = 1500
    wall_y = bay.points[bay.points[:, 2] < 0.3, 1]
    y_foot = float(np.median(wall_y[wall_y > 0]))  # the left wall's foot (y > 0)
    floor = np.c_[rng.uniform(*bay.arch_x, n), y_foot - rng.uniform(0.02, 0.4, n), rng.normal(0, 0.005, n)]
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    with_floor = dataclasses.replace(bay, points=np.r_[bay.points, floor], normals=np.r_[bay.normals, up])
    surf = fit_surface(with_floor.points, with_floor.normals, with_floor.arch_planes)
    ends, _ = surf.profile_at(np.array(surf.s_range))
    # the profile's ends stay on the walls, at the floor (within the rock's noise), as without the strip
    assert ends[:, 1].min() > -0.05, ends
    assert surf.profile_length == pytest.approx(base.profile_length, abs=0.05)
    # and the foot of a wall the scan saw down to the floor is kept: the bay's lowest points
    low = bay.points[:, 2].min()
    assert ends[:, 1].min() < low + 0.05


def test_a_foot_rounded_into_a_strip_of_floor_ends_on_the_wall(bay):
    """A wall's foot rounded into the floor (a 0.25 m quarter circle) beside a strip of floor
    0.3 m wide. The corner test took the tangent 0.4 m in as the wall's; there the profile was
    still turning, the cut fell on the floor, and the wall's continuation then ran along the
    floor and took the strip back (large_overbreak seed 5's middle bays: 0.65 m of profile,
    4 % of the bay planned on floor). The profile must end at the foot, on the wall."""
    rng = np.random.default_rng(7)
    left = bay.points[:, 1] > 0
    y_foot = float(np.median(bay.points[left & (bay.points[:, 2] < 0.3), 1]))
    r = 0.25
    keep = ~(left & (bay.points[:, 2] < r))
    th = np.linspace(0.0, np.pi / 2, int(r * np.pi / 2 / 0.04) + 1)  # from the wall at z = r to the floor
    strip = np.arange(0.04, 0.35, 0.04)
    yz = np.r_[np.c_[y_foot - r + r * np.cos(th), r - r * np.sin(th)], np.c_[y_foot - r - strip, np.zeros(len(strip))]]
    n2 = np.r_[np.c_[-np.cos(th), np.sin(th)], np.tile([0.0, 1.0], (len(strip), 1))]
    xs = np.arange(bay.arch_x[0], bay.arch_x[1] + 1e-9, 0.04)
    P = np.c_[np.repeat(xs, len(yz)), np.tile(yz, (len(xs), 1))] + rng.normal(0, 0.005, (len(xs) * len(yz), 3))
    N = np.c_[np.zeros(len(P)), np.tile(n2, (len(xs), 1))]
    surf = fit_surface(np.r_[bay.points[keep], P], np.r_[bay.normals[keep], N], bay.arch_planes)
    base = fit_surface(bay.points, bay.normals, bay.arch_planes)
    ends, _ = surf.profile_at(np.array(surf.s_range))
    foot = ends[np.argmax(ends[:, 0])]  # the left end (u is y here)
    assert foot[0] > y_foot - 0.1, foot  # at the wall's foot, not out on the floor (it was 0.35 m in)
    assert foot[1] < 0.1, foot  # and down to the floor
    assert surf.profile_length == pytest.approx(base.profile_length, abs=0.05)  # 0.26 m longer before


def test_a_steep_foot_that_bends_keeps_its_rock(bay):
    """The rounded-foot rule applies to ends that run along the floor only. A wall's lowest metre
    bulging 15 cm out and back (rubble, as on the real mine roadway's lower walls) turns the
    tangent by more than 15 deg between 0.4 and 0.8 m from the end, but stands steep: judged
    against the tangent 0.8 m in, the profile lost its foot up to 0.38 m above the floor."""
    P, N = bay.points.copy(), bay.normals.copy()
    low = (P[:, 1] > 0) & (P[:, 2] < 1.0)
    z = P[low, 2]
    P[low, 1] += 0.15 * np.sin(np.pi * z)
    n = np.c_[-np.ones(len(z)), 0.15 * np.pi * np.cos(np.pi * z)]
    N[low, 1:] = n / np.linalg.norm(n, axis=1, keepdims=True)
    surf = fit_surface(P, N, bay.arch_planes)
    ends, _ = surf.profile_at(np.array(surf.s_range))
    foot = ends[np.argmax(ends[:, 0])]
    assert foot[1] < 0.05, foot  # down to the floor (0.38 m above it when cut)
    base = fit_surface(bay.points, bay.normals, bay.arch_planes)
    assert surf.profile_length > base.profile_length  # the bulge adds, never takes away (20.89 m when cut)


def test_raster_order_bottom_up_zigzag_layers(bay):
    p = SprayParams()
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    edges = (bay.arch_x[0] + p.overrun, bay.arch_x[1] - p.overrun)  # the flange faces
    passes = raster_passes(0, surf, edges, p)
    embeds = [sp for sp in passes if sp.kind == "embed"]
    lines = [sp for sp in passes if sp.kind == "line"]
    assert passes[: len(embeds)] == embeds and len(embeds) == 4  # first layer embeds the arches first
    for sp in embeds:
        assert sp.surface[0, 2] < 0.5 and sp.surface[-1, 2] > 7.5  # foot -> crown
    assert p.layers == 2 and {sp.layer for sp in lines} == {0, 1}
    for layer in (0, 1):
        ls = [sp for sp in lines if sp.layer == layer]
        z = np.array([sp.surface[:, 2].mean() for sp in ls])
        y = np.array([sp.surface[:, 1].mean() for sp in ls])
        side_a, side_b = z[y < 0], z[y > 0]
        assert np.all(np.diff(side_a) > 0) and np.all(np.diff(side_b) > 0)  # each wall bottom-up
        # one side finished before the other starts (a line at the apex may lie on either side)
        assert np.count_nonzero(np.diff(np.sign(y[np.abs(y) > 0.1]))) == 1
        # zig-zag: consecutive lines run in opposite directions along x
        d = np.array([np.sign(sp.surface[-1, 0] - sp.surface[0, 0]) for sp in ls])
        assert np.all(d[1:] == -d[:-1])
        # second layer: every line runs over the flange to the arch's centre plane and, the bay
        # being the whole job here, onto the neighbouring lining by the seam overlap; first
        # layer: the lines leave the strip along each arch that its embed pass lays, and at an
        # arch that ends the job a share of that pass's extra too
        e = 0.0 if layer else (1 - p.rebound) * p.flow_rate_m3_s / (p.embed_speed * p.layer_thickness)
        e *= 1 + _SEAM_STRIP_SHARE * p.seam_embed_factor
        for sp in ls:
            assert min(sp.surface[0, 0], sp.surface[-1, 0]) == pytest.approx(bay.arch_x[0] - p.seam_overlap + e,
                                                                              abs=1e-6)
            assert max(sp.surface[0, 0], sp.surface[-1, 0]) == pytest.approx(bay.arch_x[1] + p.seam_overlap - e,
                                                                              abs=1e-6)
    # both arches end this job: their embed passes lay seam_embed_factor more (run slower)
    assert all(sp.speed == pytest.approx(p.embed_speed / (1 + p.seam_embed_factor)) for sp in embeds)
    inner = raster_passes(0, surf, edges, p, seams=(False, False))
    assert all(sp.speed == pytest.approx(p.embed_speed) for sp in inner if sp.kind == "embed")
    s0 = sorted(sp.s for sp in lines if sp.layer == 0)
    s1 = sorted(sp.s for sp in lines if sp.layer == 1)
    # one comb over both layers, stretched to end foot_overrun past both feet
    assert min(s0[0], s1[0]) == pytest.approx(surf.s_range[0] - p.foot_overrun, abs=1e-9)
    assert max(s0[-1], s1[-1]) == pytest.approx(surf.s_range[1] + p.foot_overrun, abs=1e-9)
    spacing = np.median(np.diff(s0))
    assert spacing == pytest.approx(p.spacing, rel=0.02)
    assert np.allclose(np.diff(s0), spacing) and np.allclose(np.diff(s1), spacing)
    assert (s1[0] - s0[0]) == pytest.approx(spacing / 2, rel=1e-6)  # layers offset by half a spacing
    # the speed lays one layer with the realised spacing: v * layer * spacing = (1 - rebound) Q
    v = {sp.speed for sp in lines}
    assert len(v) == 1
    assert v.pop() * p.layer_thickness * spacing == pytest.approx((1 - p.rebound) * p.flow_rate_m3_s, rel=1e-9)


def test_plan_verifies_with_zero_violations(boom, bay, planned):
    rep = verify(planned.trajectory, boom, bay.points, bay.normals, geometry_stride=3)
    assert rep.ok, rep.summary()
    for k in ("position", "velocity", "acceleration", "jerk", "standoff", "angle", "keep_off"):
        assert rep.violations[k] == 0
    assert rep.worst["standoff"] <= 0.05 and rep.worst["angle"] <= 10.0
    assert rep.spray_samples > 1000
    assert planned.trajectory.dt <= 0.02


def test_turnarounds_the_two_ends_plane_refuses_are_judged_on_the_surface(boom, bay, planned, monkeypatch):
    """A spray-on turnaround is first judged on the plane its two ends aim at; where that
    refuses (large_overbreak's first bay, whose lines lean up a wall's foot: 12 turnarounds of
    the demo's plan, each a stop and a spray-off move instead), the planner judges it on the
    areas' own surface with half the verifier's tolerances. Here the plane check refuses every one: the surface
    check keeps them sprayed, and the trajectory still verifies on every 3rd sample; on a
    surface 4 cm nearer the nozzle it refuses them."""
    from scipy.spatial import cKDTree

    import planner.plan as plan_mod
    from planner.verify import surface_stats

    monkeypatch.setattr(plan_mod, "_turn_aims_well", lambda *a, **k: False)
    plan = plan_areas([bay], boom, SprayParams())
    on = [s for s in plan.segments if getattr(s, "kind", "") == "turnaround" and s.spray_on]
    before = [s for s in planned.segments if getattr(s, "kind", "") == "turnaround" and s.spray_on]
    assert len(on) >= 0.9 * len(before) > 50
    rep = verify(plan.trajectory, boom, bay.points, bay.normals, geometry_stride=3)
    assert rep.ok, rep.summary()
    assert rep.violations["standoff"] == 0 and rep.violations["angle"] == 0
    near = bay.points + 0.04 * bay.normals
    tree = cKDTree(near)
    geo = (tree, near, bay.normals, *surface_stats(tree, near, 0.15))
    p = SprayParams()
    assert not any(plan_mod._turn_aims_on_surface(s, boom, p, geo, 0.0) for s in on[:10])
    tree = cKDTree(bay.points)
    geo = (tree, bay.points, bay.normals, *surface_stats(tree, bay.points, 0.15))
    assert all(plan_mod._turn_aims_on_surface(s, boom, p, geo, s.lean_deg) for s in on[:10])


def test_pass_speed_builds_the_layer(boom, bay, planned):
    p = SprayParams()
    segs = [s for s in planned.segments if isinstance(s, PassSegment)]
    layer1 = [s for s in segs if s.kind == "line" and s.layer == 1]
    # the comb of lines is stretched a little to end foot_overrun past both feet
    v_expected = (1 - p.rebound) * p.flow_rate_m3_s / (p.layer_thickness * p.spacing)
    plain = [s for s in layer1 if not s.lean_deg]
    assert all(s.speed == pytest.approx(plain[0].speed, rel=1e-9) for s in plain)
    assert plain[0].speed == pytest.approx(v_expected, rel=0.02)
    # a line leaned beyond the allowed angle (a foot) keeps the layer's speed: its footprint
    # stretches along the profile, but it lays the same material per metre of line
    leaned = [s for s in layer1 if s.lean_deg]
    assert leaned and all(s.speed == pytest.approx(plain[0].speed, rel=1e-9) for s in leaned)
    assert p.min_speed <= v_expected <= p.max_speed
    # Total spray-on time (turnarounds included: they spray over the arch) deposits the target
    # over what the lines cover: the bay's lining (arch centre to arch centre), the seam overlap
    # past both arches and what the slower embed passes at both seams add net (the bay is the
    # whole job), and the foot overrun past both feet (within 4 %).
    bay_rep = planned.bays[0]
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    span = bay.arch_x[1] - bay.arch_x[0]
    e = (1 - p.rebound) * p.flow_rate_m3_s / (p.embed_speed * p.layer_thickness)
    seam_fill = (1 - _SEAM_STRIP_SHARE) * p.seam_embed_factor * e / p.layers
    covered = (span + 2 * p.seam_overlap + 2 * seam_fill) * (surf.profile_length + 2 * p.foot_overrun)
    assert bay_rep.spray_time_s == pytest.approx(p.lower_bound_s(covered), rel=0.04)
    assert bay_rep.area_m2 == pytest.approx(span * surf.profile_length, rel=1e-3)
    # a one-bay job pays for its two seams: about 0.2 m of a 1 m bay lands on the neighbours
    assert 0.75 < bay_rep.efficiency <= 1.0
    # the turnarounds spray: all but the moves between sides, layers and embed passes
    turns = [s for s in planned.segments if getattr(s, "kind", "") == "turnaround"]
    assert len(turns) > 0.8 * len([s for s in segs if s.kind == "line"]) and all(s.spray_on for s in turns)
    # only the wall feet at floor level (the nozzle would be on the floor) may be out of reach
    lost = bay_rep.unreachable_m2
    assert lost < 0.02 * bay_rep.area_m2
    assert all(u["z_range"][1] < 0.3 for u in bay_rep.unreachable)


def test_trajectory_json_round_trip(planned):
    from planner import JointTrajectory

    obj = planned.trajectory.to_json()
    assert set(obj) == {"joint_names", "dt", "points", "spray", "limits", "leaned"}
    assert set(obj["points"][0]) == {"time_from_start", "positions", "velocities", "accelerations", "spray_on"}
    assert set(obj["spray"]) >= {"flow_rate_m3_s", "rebound", "sigma_ref", "standoff"}
    back = JointTrajectory.from_json(obj)
    assert np.allclose(back.positions, planned.trajectory.positions, atol=1e-6)
    assert planned.trajectory.to_csv().count("\n") == len(obj["points"]) + 1


def test_verifier_catches_a_too_fast_trajectory(boom, planned):
    from planner import JointTrajectory

    t = planned.trajectory
    fast = JointTrajectory(t.joint_names, t.dt, t.time_from_start, t.positions, t.velocities * 1.5,
                           t.accelerations * 2.3, t.spray_on, t.spray, t.limits)
    sub = JointTrajectory(t.joint_names, t.dt, t.time_from_start[:1000], t.positions[::2][:1000],
                          t.velocities[::2][:1000], t.accelerations[::2][:1000], t.spray_on[::2][:1000],
                          t.spray, t.limits)
    assert not verify(fast, boom).ok
    rep = verify(sub, boom)  # positions now twice as far apart per dt: velocity doubles
    assert rep.violations["velocity"] > 0 or rep.violations["consistency"] > 0


@pytest.mark.slow  # 20-27 s on a 2-core machine (fourteenth session)
def test_unreachable_bay_is_reported_with_a_suggestion(boom):
    near = synth_bay(7.575, 8.425, area_id=3)
    res = plan_areas([near], boom, SprayParams())
    b = res.bays[0]
    assert b.unreachable and b.unreachable_m2 > 1.0
    assert all(u["z_range"][0] <= u["z_range"][1] for u in b.unreachable)
    assert "move the rig -" in b.suggestion  # the bay is too near: back off
    assert b.rig_shift_m < 0 and f"{b.rig_shift_m:+.1f} m" in b.suggestion
    assert b.as_dict()["rig_shift_m"] == b.rig_shift_m
    assert verify(res.trajectory, boom, near.points, near.normals, geometry_stride=5).ok


def test_from_where_the_plan_suggests_the_skipped_parts_are_reached(boom):
    # the demo moves the rig by the bay report's rig_shift_m and plans again (large_overbreak:
    # 1.53 of its bays' m^2 unreachable -> 0.04); the areas go along by the move
    from sprayplan.pipeline import shifted_areas

    near = synth_bay(8.5, 9.35)
    here = plan_areas([near], boom, SprayParams()).bays[0]
    assert here.unreachable_m2 > 0.3 and here.rig_shift_m is not None and here.rig_shift_m < 0
    moved = shifted_areas([near], here.rig_shift_m)[0]
    assert np.allclose(moved.points, near.points - [here.rig_shift_m, 0, 0])
    on = np.array([[near.arch_x[0], 2.0, 5.0], [near.arch_x[1], -4.0, 1.0]])  # on the arch planes: stay on them
    d = np.array([here.rig_shift_m, 0.0, 0.0])
    assert np.allclose(np.einsum("ij,ij->i", on - d, moved.arch_planes[:, :3]) + moved.arch_planes[:, 3], 0.0)
    there = plan_areas([moved], boom, SprayParams()).bays[0]
    assert there.unreachable_m2 < 0.1 * here.unreachable_m2
    assert there.area_m2 == pytest.approx(here.area_m2, rel=1e-6)


@pytest.mark.slow  # 20-27 s on a 2-core machine (fourteenth session)
def test_nothing_reachable_raises(boom):
    with pytest.raises(SprayplanError, match="nothing"):
        plan_areas([synth_bay(3.075, 3.925)], boom, SprayParams())


def test_area_in_wrong_frame(boom, bay):
    moved = bay.transformed(np.eye(4), "lidar")
    with pytest.raises(BadInput, match="base frame"):
        plan_areas([moved], boom)


def test_arch_planes_closer_than_two_flanges(boom, bay):
    # the planes are the arches' centres: 0.1 m apart leaves no bay between two 0.15 m flanges
    from perception.area import SprayArea

    x = bay.arch_x[0]
    squeezed = SprayArea(bay.id, bay.points, bay.normals, (x, x + 0.1),
                         np.array([[1.0, 0, 0, -x], [1.0, 0, 0, -(x + 0.1)]]), 1.0)
    with pytest.raises(BadInput, match="spray area 0.*no bay between"):
        plan_areas([squeezed], boom)


def test_params_reject_unknown_and_bad_values():
    with pytest.raises(BadInput, match="unknown keys"):
        SprayParams.from_dict({"standof": 1.5})
    with pytest.raises(BadInput, match="dt"):
        SprayParams(dt=0.05)
    with pytest.raises(BadInput, match="rebound"):
        SprayParams(rebound=1.2)
    with pytest.raises(BadInput, match="skip_out_of_tolerance"):  # a YAML "yes" read as a string
        SprayParams.from_dict({"skip_out_of_tolerance": "yes"})
    assert SprayParams(target_thickness=0.05).layers == 1
    assert SprayParams(target_thickness=0.15).layers == 3


def test_reversed_pass_keeps_length_and_speed(boom, bay):
    p = SprayParams()
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    sp = [s for s in raster_passes(0, surf, (bay.arch_x[0] + p.overrun, bay.arch_x[1] - p.overrun), p)
          if s.kind == "line"][5]
    assert sp.reversed().length == pytest.approx(sp.length, rel=1e-12)
    from kinematics import NozzleIK

    ik = NozzleIK(boom, position_tol=1e-6, axis_tol=1e-6)
    out = []
    for s in (sp, sp.reversed()):
        nozzle = s.surface + p.standoff * s.normals
        sol = ik.solve_path(nozzle, -s.normals, max_jump=0.05)
        out.append(pass_segment(s.surface, sol.q, 0.15, boom.limits, 0, "line", 0))
    assert out[0].length == pytest.approx(out[1].length, rel=1e-9)
    assert out[0].speed == pytest.approx(out[1].speed, rel=1e-9)
    assert out[0].duration == pytest.approx(out[1].duration, rel=1e-9)


def test_tighter_limits_are_never_faster(boom):
    from kinematics.limits import JointLimits

    small = synth_bay(11.075, 11.925)
    p = SprayParams(target_thickness=0.05, embed_arches=False)
    fast = plan_areas([small], boom, p)
    lim = boom.limits
    boom.limits = JointLimits(lim.names, lim.lower, lim.upper, lim.velocity * 0.5,
                              lim.acceleration * 0.5, lim.jerk * 0.5, "test")
    try:
        slow = plan_areas([small], boom, p)
        assert verify(slow.trajectory, boom).ok
    finally:
        boom.limits = lim
    assert slow.total_time_s >= fast.total_time_s
    assert math.isclose(slow.bays[0].spray_time_s, fast.bays[0].spray_time_s, rel_tol=0.05) or \
        slow.bays[0].slowed


def test_samples_lie_where_asked_on_a_coarse_point_grid():
    # the rock of the simulator: a 0.1 m grid; lines a spacing apart must land a spacing apart
    coarse = synth_bay(10.075, 10.925, step=0.1, noise=0.0)
    surf = fit_surface(coarse.points, coarse.normals, coarse.arch_planes)
    s = np.arange(2.0, 6.0, 0.375)  # up the wall and into the crown
    P, N = surf.sample(np.full(len(s), 10.5), s, 0.15, 0.3)
    gaps = np.linalg.norm(np.diff(P, axis=0), axis=1)
    assert np.allclose(gaps, 0.375, atol=0.015), gaps
    assert np.allclose(np.linalg.norm(N, axis=1), 1.0)


def test_a_run_cut_short_by_the_keep_off_leaves_room_to_brake(boom):
    # Recorded from the demo's scene perceived with a spurious bay at the boom's near reach:
    # an embed run that the keep-off distance ends after 12 cm, with the telescope extending.
    # Braking from its end carried the boom within 0.3 m of the scan, no move from there kept
    # off the rock, and every pass of the next bay was skipped (0 of 121 planned).
    from planner.clearance import Clearance
    from planner.plan import _brake_room, _move_clear

    case = np.load(Path(__file__).parent / "data" / "brake_room_case.npz")
    seg = PassSegment(case["sigma"], case["Q"], float(case["speed"]), 0, "embed", 0, float(case["speed"]))
    clearance = Clearance(boom, case["points"].astype(float), cap=0.4)
    zero = np.zeros(boom.nq)
    end = seg.end_state()
    assert clearance.of(end[0][None])[0][0] >= 0.3  # the run itself keeps off
    from planner.timing import ruckig_move

    assert not _move_clear(ruckig_move(boom.limits, end, (end[0], zero, zero)), clearance, 0.3)
    cut, given_up = _brake_room(seg, boom.limits, clearance, 0.3)
    assert 0 < given_up <= 0.5 * seg.length
    assert cut.length == pytest.approx(seg.length - given_up)
    stop = cut.end_state()
    assert _move_clear(ruckig_move(boom.limits, stop, (stop[0], zero, zero)), clearance, 0.3)


def test_a_move_from_speed_is_checked_against_the_limits_it_really_reaches(boom):
    # Recorded on the large-overbreak scene: leaving an embed pass with the telescope
    # retracting at 0.485 m/s. Ruckig reported the telescope's minimum as 7.029 m; sampled,
    # the move reached 7.001 m, below the 7.012 m limit, and the demo failed its limit check.
    from planner.timing import ruckig_move

    start = ([-0.31848974988064604, -0.18889427538554912, 7.165159824891853, 1.6984683260578728,
              -1.4049017243263753], [-0.03439511501564682, 0.022539351558768107, -0.485, -0.012976670235410425,
                                     0.2553156184003751], [0.0] * 5)
    target = ([0.16458753119140035, 0.2769497466676479, 7.610261315134833, 1.642971960890907, 1.0322186152528305],
              [-0.0021852984198273318, 0.032108769662716016, -0.1498300404035577, -0.030449621568479735,
               -0.0972235222411947], [0.0] * 5)
    start, target = (tuple(np.array(v) for v in s) for s in (start, target))
    with pytest.raises(SprayplanError, match="position limits"):  # the planner then takes another way
        ruckig_move(boom.limits, start, target)


def test_a_pass_is_planned_only_where_the_boom_can_stop_after_it(boom):
    """Recorded on large_overbreak seed 8's touch-up: a patch line ended with the telescope at
    7.143 m retracting at 0.478 m/s, 0.13 m from its 7.012 m limit. Braking takes it to 6.981 m,
    so no move followed it, the fallback stop neither, and planning the touch-up failed. The
    planner now skips such a pass (``can_stop``); away from the limit, or slower, it stops."""
    from planner.timing import can_stop

    q = np.array([0.29487, -0.07967, 7.14283, -2.26571, -1.23414])
    qd = np.array([0.02044, -0.00319, -0.478, -0.01502, 0.03403])
    zero = np.zeros(5)
    assert not can_stop(boom.limits, (q, qd, zero))
    assert can_stop(boom.limits, (q, -qd, zero))  # moving away from the limit
    assert can_stop(boom.limits, (q, 0.5 * qd, zero))  # a quarter of the braking distance
    assert can_stop(boom.limits, (q, zero, zero))


def test_feet_out_of_reach_lean_up_the_wall_and_the_verifier_judges_the_lean(boom, bay, planned):
    from planner import JointTrajectory

    rep_bay = planned.bays[0]
    # the lowest lines (the nozzle would be on the floor) lean 15 deg up the wall, reported
    assert rep_bay.leaned and all(e["z_range"][1] < 0.3 and e["angle_deg"] > 10 for e in rep_bay.leaned)
    assert rep_bay.max_angle_deg == max(e["angle_deg"] for e in rep_bay.leaned)
    traj = planned.trajectory
    assert traj.leaned and all(a < b and 10 < d <= 45 for a, b, d in traj.leaned)
    obj = traj.to_json()
    assert JointTrajectory.from_json(obj).leaned == traj.leaned
    rep = verify(traj, boom, bay.points, bay.normals, geometry_stride=3)
    assert rep.leaned > 0 and rep.violations["angle"] == 0 and rep.worst["angle"] <= 10.0
    assert 10.0 < rep.worst["angle_leaned"] <= 25.0
    # the same samples without the intervals: the verifier counts those leans as violations
    bare = JointTrajectory(traj.joint_names, traj.dt, traj.time_from_start, traj.positions, traj.velocities,
                           traj.accelerations, traj.spray_on, traj.spray, traj.limits)
    assert verify(bare, boom, bay.points, bay.normals, geometry_stride=3).violations["angle"] > 0
    # with no lean allowed those feet are left unsprayed and reported unreachable
    strict = plan_areas([bay], boom, SprayParams(max_lean_deg=0.0))
    assert not strict.trajectory.leaned and not strict.bays[0].leaned
    assert strict.bays[0].unreachable_m2 > planned.bays[0].unreachable_m2 + 0.1


def test_feet_the_embed_passes_miss_take_full_length_first_layer_lines(boom, bay, planned):
    """The embed passes along the low-x arch stop short of the floor (the nozzle would sit on it):
    the first layer's lines there run on to that arch instead of leaving the strip beside it to
    them. (Before, those strips got the second layer only: on the demo the feet beside every arch
    were 30-50 % thin.) At the other arch the embed passes reach the foot, and the lines keep
    leaving its strip to them (running on there too doubled the layer: the inclined demo's
    shared arch read 112-115 mm)."""

    def aims(seg):
        T = np.array([boom.T_base_frame(q) for q in seg.waypoints])
        return T[:, :3, 3] + SprayParams().standoff * T[:, :3, 2]

    span = bay.arch_x[1] - bay.arch_x[0]
    passes = [(s, aims(s)) for s in planned.segments if isinstance(s, PassSegment) and s.layer == 0]
    embeds = [h for s, h in passes if s.kind == "embed"]
    lines = [h for s, h in passes if s.kind == "line"]
    x_mid = 0.5 * (bay.arch_x[0] + bay.arch_x[1])
    for side in (1, -1):
        low = [h for h in embeds if np.sign(h[:, 1].mean()) == side and h[:, 0].mean() < x_mid]
        high = [h for h in embeds if np.sign(h[:, 1].mean()) == side and h[:, 0].mean() > x_mid]
        assert min(h[:, 2].min() for h in low) > 0.1  # the case under test: they miss the very foot
        assert min(h[:, 2].min() for h in high) < 0.05  # these reach it
        wall = [h for h in lines if np.sign(h[:, 1].mean()) == side]
        foot = min(wall, key=lambda h: h[:, 2].mean())
        mid = [h for h in wall if 2.0 < h[:, 2].mean() < 4.0]
        assert mid and all(np.ptp(h[:, 0]) < 0.8 * span for h in mid)  # beside the embed strips
        assert foot[:, 0].min() < bay.arch_x[0] + 1e-6, (side, foot[:, 0].min())  # on to the low arch
        assert foot[:, 0].max() == pytest.approx(max(h[:, 0].max() for h in mid), abs=0.03)  # not the high


def test_bad_leaned_intervals_and_lean_limits_are_refused(planned):
    from planner import JointTrajectory

    obj = planned.trajectory.to_json()
    obj["leaned"] = [[5.0, 2.0, 15.0]]
    with pytest.raises(BadInput, match="leaned"):
        JointTrajectory.from_json(obj)
    with pytest.raises(BadInput, match="max_lean_deg"):
        SprayParams(max_lean_deg=85.0)


def test_pass_smoothing_keeps_a_curved_pass_on_its_curve_to_the_end():
    from planner.raster import _smooth

    # a quarter circle of radius 4.5 m sampled every 2 cm, smoothed over 15 cm: the ends stay
    # on the circle (padding with the end value bent the last 10 cm off it by 1-4 cm)
    a = np.linspace(0.0, np.pi / 2, int(4.5 * np.pi / 2 / 0.02))
    P = np.c_[np.zeros_like(a), 4.5 * np.sin(a), 4.5 * np.cos(a)]
    N = -P / 4.5
    Ps, Ns = _smooth(P, N, 0.02, 0.15)
    r = np.linalg.norm(Ps[:, 1:], axis=1)
    assert np.allclose(Ps[[0, -1]], P[[0, -1]])
    assert np.max(np.abs(r - 4.5)) < 0.003  # inside: sigma^2 / 2R = 2.5 mm, as any Gaussian smoothing


def test_a_gap_in_the_crown_data_is_bridged_along_the_arch():
    # A 4.5 m crown with no points over 1.6 m of it (a far bay's crown at grazing angles): the
    # profile crossed such a gap on its chord, 6.8 cm inside the rock at its middle, and took
    # its normals from points a metre away. Both now follow the arch.
    rng = np.random.default_rng(3)
    ang = rng.uniform(np.radians(30), np.radians(150), 6000)
    ang = ang[np.abs(ang - np.pi / 2) > np.radians(10)]
    x = rng.uniform(0.0, 1.0, len(ang))
    P = np.c_[x, 4.5 * np.cos(ang), 4.5 * np.sin(ang)]
    N = -np.c_[np.zeros_like(x), np.cos(ang), np.sin(ang)]
    surf = fit_surface(P, N, np.array([[1.0, 0, 0, 0.0], [1.0, 0, 0, -1.0]]))
    s = np.linspace(surf.s_apex - 0.8, surf.s_apex + 0.8, 17)
    Ps, Ns = surf.sample(np.full(len(s), 0.5), s, 0.15, 0.3)
    r = np.hypot(Ps[:, 1], Ps[:, 2])
    assert np.max(np.abs(r - 4.5)) < 0.01
    radial = -Ps[:, 1:] / r[:, None]
    assert np.degrees(np.arccos(np.clip(np.sum(Ns[:, 1:] * radial, axis=1), -1, 1))).max() < 3.0


def test_a_bay_partly_unscanned_reports_what_was_planned_on_no_data(boom, bay, planned):
    """Where no point measures the surface (the far bay's crown in the demo: no ring reaches it)
    the plan bridges the gap along the profile and says how much of the bay that is."""
    import dataclasses

    assert planned.bays[0].unobserved_m2 < 0.1 and not planned.bays[0].unobserved_z
    # nothing of it is lost either (its embed passes' misses at the feet take full-length lines):
    # no rig move is suggested
    assert planned.bays[0].unreachable_m2 < 0.005 and planned.bays[0].suggestion == ""
    # cut a crown patch 3 m along the profile, the bay's full width, out of the scan
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    s_mid = 0.5 * (surf.s_range[0] + surf.s_range[1])
    keep = np.abs(surf.s_of_point - s_mid) > 1.5
    holed = dataclasses.replace(bay, points=bay.points[keep], normals=bay.normals[keep])
    rep = plan_areas([holed], boom, SprayParams()).bays[0]
    # 3 m less a footprint (2 sigma_ref = 0.3 m) at each edge of the hole, times the bay's 1 m
    print(f"unobserved {rep.unobserved_m2} m2 at z {rep.unobserved_z}")
    assert 1.9 < rep.unobserved_m2 < 3.0, rep.unobserved_m2
    assert rep.unobserved_z[0] > 6.0 and rep.unobserved_z[1] < 8.5  # the crown
    assert rep.as_dict()["unobserved_z"] == list(rep.unobserved_z)


def test_an_unscanned_patch_gets_a_view_that_looks_at_it(boom, bay):
    """Before planning, the rig can look again where no point measures a bay: the patch, its
    middle and normal, and a boom pose that aims the nozzle (camera and LiDAR beside it) at it."""
    import dataclasses

    from kinematics.ik import NozzleIK
    from planner.rescan import unobserved_views, view_pose

    assert unobserved_views([bay]) == []  # the whole bay is scanned
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    s_mid = 0.5 * (surf.s_range[0] + surf.s_range[1])
    keep = np.abs(surf.s_of_point - s_mid) > 1.5  # a crown patch 3 m along the profile
    holed = dataclasses.replace(bay, points=bay.points[keep], normals=bay.normals[keep])
    (patch,) = unobserved_views([holed])
    assert patch.area_id == bay.id and 1.9 < patch.area_m2 < 3.0  # as the plan's report counts it
    assert patch.z_range[0] > 6.0
    # its middle is the crown's middle: the hole's points' nearest are 1.5 m away along the profile
    hole = bay.points[~keep]
    assert np.min(np.linalg.norm(hole - patch.centre, axis=1)) < 0.15
    assert patch.normal[2] < -0.95  # out of the rock, down from the crown
    q = view_pose(patch, NozzleIK(boom))
    assert q is not None
    T = boom.T_base_frame(q)  # the nozzle (the tool), spraying along its z
    assert np.linalg.norm(T[:3, 3] - (patch.centre + 3.0 * patch.normal)) < 1e-3  # 3 m off it
    assert T[:3, 2] @ -patch.normal > 0.999  # looking at it


def test_a_wall_the_scan_saw_only_above_its_foot_gets_a_view(boom, bay):
    """An oblique view sees one wall's upper part only (the inclined scene's first bay ended its
    profile 4.3 m up the wall): the plan's lines stop there and nothing inside the profile is
    unmeasured, so the wall below is a patch of its own, aimed at halfway down."""
    import dataclasses

    from kinematics.ik import NozzleIK
    from planner.rescan import unobserved_views, view_pose

    cut = (bay.points[:, 1] < 0) & (bay.points[:, 2] < 3.0)  # the y < 0 wall below 3 m
    short = dataclasses.replace(bay, points=bay.points[~cut], normals=bay.normals[~cut])
    (patch,) = unobserved_views([short, bay])  # the intact bay gives the floor's level
    assert patch.area_id == bay.id and patch.centre[1] < 0
    assert patch.z_range[1] > 2.7 and patch.z_range[0] < 0.5
    assert 0.5 < patch.centre[2] < 2.5 and abs(patch.normal[2]) < 1e-9 and patch.normal[1] > 0.9
    assert 2.0 < patch.area_m2 < 3.5  # about 3 m of wall, the bay's 0.85 m wide
    assert view_pose(patch, NozzleIK(boom)) is not None



def test_a_section_far_along_the_tunnel_has_its_normals_face_the_rig_across_the_axis():
    """Normals of a section 10 m ahead face the tunnel's axis, whatever the sign of their axial part."""
    rng = np.random.default_rng(3)
    t = rng.uniform(-0.2, np.pi + 0.2, 3000)
    P = np.c_[rng.uniform(9.5, 11.5, 3000), 2.6 * np.cos(t), 2.6 * np.sin(t) + 1.0]
    inward = -np.c_[np.zeros(3000), np.cos(t), np.sin(t)]
    N = inward + np.c_[rng.uniform(-0.4, 0.4, 3000), np.zeros((3000, 2))]  # rough rock: tilted along x
    N *= rng.choice([-1.0, 1.0], 3000)[:, None]  # and estimated with either sign
    for arch_x in ((10.0, 11.0), None):
        area = area_from_surface(P, N, 0, arch_x)
        toward_axis = -(area.points - [0.0, 0.0, 1.0]) * [0.0, 1.0, 1.0]
        assert np.all(np.sum(area.normals * toward_axis, axis=1) > 0), arch_x


def test_the_verifier_judges_a_footprint_by_the_normals_that_face_its_way():
    """Normals of facets, debris or a scan line's own plane in a footprint do not tilt its plane."""
    from scipy.spatial import cKDTree

    from planner.verify import pose_geometry, surface_stats

    rng = np.random.default_rng(5)
    g = np.arange(-1.0, 1.0, 0.05)
    P = np.c_[np.stack(np.meshgrid(g, g), -1).reshape(-1, 2), np.zeros(len(g) ** 2)]
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1)) * rng.choice([-1.0, 1.0], len(P))[:, None]
    junk = rng.random(len(P)) < 0.3  # 30 % of the normals lie in the surface's own plane
    N[junk] = np.c_[np.ones(junk.sum()), rng.uniform(-0.3, 0.3, junk.sum()), np.zeros(junk.sum())]
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    tree = cKDTree(P)
    spacing, full = surface_stats(tree, P, 0.15)
    o = np.array([[0.1, -0.2, 1.5], [0.3, 0.2, 1.52]])
    a = np.tile([0.0, 0.0, -1.0], (2, 1))
    err, ang, status = pose_geometry(o, a, tree, P, N, 1.5, 0.15, spacing, full)
    assert np.all(status == 0)
    assert np.all(ang < 1.0), ang  # a plain mean of every normal read 15-25 deg
    assert np.all(err < 0.025), err


def test_a_pass_is_cut_where_its_footprint_would_break_the_tolerances():
    """Targets over a 20 cm ledge on the rock are left out; those beside it, checked or not, are kept."""
    from scipy.spatial import cKDTree

    from planner.plan import _tolerance_runs
    from planner.verify import surface_stats

    g = np.arange(-1.5, 1.5, 0.03)
    P = np.c_[np.stack(np.meshgrid(g, g), -1).reshape(-1, 2), np.zeros(len(g) ** 2)]
    P[(P[:, 0] > 0.2) & (P[:, 0] < 0.8), 2] = 0.2  # a ledge 20 cm proud of the rock
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    tree = cKDTree(P)
    params = SprayParams()
    x = np.arange(-1.0, 1.4001, params.sample_step)
    O = np.c_[x, np.zeros_like(x), np.full_like(x, params.standoff)]
    A = np.tile([0.0, 0.0, -1.0], (len(x), 1))
    runs = _tolerance_runs([(0, len(x), np.zeros((len(x), 1)))], O, A, (tree, P, N, *surface_stats(tree, P, 0.15)),
                           0.0, params)
    kept = np.zeros(len(x), bool)
    for a, b, Q in runs:
        kept[a:b] = True
        assert len(Q) == b - a
    assert kept[np.abs(x - 0.5) < 0.3].sum() == 0  # over the ledge: 20 cm off the standoff
    assert kept[x < -0.15].all() and kept[x > 1.15].all()  # a footprint (30 cm) or more beside it


@pytest.fixture(scope="module")
def duct_plan(boom, bay):
    """The bay planned with a duct under the left crown (keep-off points, 0.55 m radius): the
    plan, every detour the planner looked for (its arguments, the moves it returned), and the
    keep-off cloud."""
    import planner.plan as plan_mod

    xs, ang = np.arange(9.0, 12.0, 0.03), np.arange(0.0, 2 * np.pi, 0.03 / 0.55)
    X, A = np.meshgrid(xs, ang)
    c = 4.5 - 0.4 - 0.55  # design-line radius less the gap and the duct's radius, 45 deg up on the left
    duct = np.c_[X.ravel(), c * np.sqrt(0.5) + 0.55 * np.cos(A.ravel()), 3.5 + c * np.sqrt(0.5)
                 + 0.55 * np.sin(A.ravel())]
    detour, cases = plan_mod._detour, []

    def recorded(*args):
        out = detour(*args)
        cases.append((args, out))
        return out

    cloud = np.r_[bay.points, duct]
    plan_mod._detour = recorded
    try:
        plan = plan_areas([bay], boom, SprayParams(), keep_off_points=cloud)
    finally:
        plan_mod._detour = detour
    return plan, cases, cloud


def test_moves_around_an_obstacle_take_the_quickest_clear_detour(duct_plan):
    """Where the direct move between two runs would pass within the keep-off distance (here of
    the duct), the planner takes the quickest clear route through rest poses with the telescope
    pulled in; until the thirteenth session it always went through one rest pose in the middle
    of the section (the dusty demo: 4.6-9.5 s per such move where the direct one takes 1.1-4.4 s)."""
    from planner.plan import _move_clear
    from planner.timing import ruckig_move

    plan, cases, _ = duct_plan
    assert cases
    zero = np.zeros(5)
    gains = []
    for (lim, _pris, state, target, safe, clearance, keep_off, aid, kind), moves in cases:
        if moves is None:
            continue
        assert all(_move_clear(m, clearance, keep_off) for m in moves)
        np.testing.assert_allclose(moves[0].evaluate(np.array([0.0]))[0][0], state[0], atol=1e-6)
        np.testing.assert_allclose(moves[-1].evaluate(np.array([moves[-1].duration]))[0][0], target[0], atol=1e-6)
        # the old route: through the section's middle, braking first where its first leg swings in
        via = (safe, zero, zero)
        old = [ruckig_move(lim, state, via, aid, kind), ruckig_move(lim, via, target, aid, kind)]
        if not _move_clear(old[0], clearance, keep_off):
            rest = (state[0], zero, zero)
            old = [ruckig_move(lim, state, rest, aid, kind), ruckig_move(lim, rest, via, aid, kind), old[1]]
        if all(_move_clear(m, clearance, keep_off) for m in old):
            new_t, old_t = sum(m.duration for m in moves), sum(m.duration for m in old)
            assert new_t <= old_t + 1e-9
            gains.append(old_t - new_t)
        else:
            gains.append(math.inf)  # the old route would have skipped the run
    assert gains and max(gains) > 1.0


def test_detours_also_try_rest_poses_drawn_at_random_and_keep_the_quickest(duct_plan, monkeypatch):
    """Besides the structured rest poses (midpoints, pulls, turn-then-swing), the detour search
    times the quickest of a seeded draw of rest poses by their rest-to-rest bound: a wrist
    turned and a nozzle tilted away from the duct together with a swing, which none of the
    structured ones combines. Measured here: one of the four detours 8.1 s quicker, the others
    as quick. The search is deterministic."""
    import planner.plan as plan_mod

    _, cases, _ = duct_plan
    gains = []
    for args, moves in cases:
        if moves is None:
            continue
        new_t = sum(m.duration for m in moves)
        again = plan_mod._detour(*args)
        assert again is not None and sum(m.duration for m in again) == pytest.approx(new_t, abs=1e-9)
        with monkeypatch.context() as m:
            m.setattr(plan_mod, "DETOUR_TRIES", 0)
            structured = plan_mod._detour(*args)
        old_t = math.inf if structured is None else sum(m.duration for m in structured)
        assert new_t <= old_t + 1e-9
        gains.append(old_t - new_t)
    assert gains and max(gains) > 2.0


def test_the_rest_to_rest_bound_is_ruckigs_time(boom):
    """``_rest_time``, the seven-phase jerk-limited profile per joint, is what Ruckig takes for
    a move from rest to rest (to its 0.1 % margin on the limits), so the draw is ordered by it."""
    from planner.plan import _rest_time
    from planner.timing import ruckig_move

    lim, zero = boom.limits, np.zeros(5)
    rng = np.random.default_rng(1)
    for _ in range(40):
        q0 = lim.lower + rng.random(5) * (lim.upper - lim.lower)
        q1 = np.clip(q0 + rng.normal(0.0, 0.1, 5) * (lim.upper - lim.lower) * rng.random(), lim.lower, lim.upper)
        t = ruckig_move(lim, (q0, zero, zero), (q1, zero, zero)).duration
        assert t == pytest.approx(_rest_time(q1 - q0, lim)[0], rel=2e-3)


def test_an_embed_pass_cut_by_an_obstacle_leaves_its_strip_to_the_lines_only_where_it_missed(boom, bay, duct_plan):
    """A duct under the left crown (keep-off points, 0.55 m radius) cuts the embed passes on that
    side above 5.8 m: over a fifth of each is lost (a third until the thirteenth session, when the
    planner found detours around the duct to the passes' ends above it). The first layer's lines
    run on to the arches only where the embed passes missed; below, where they sprayed, the lines
    keep leaving the strip to them. (Before, an embed pass that lost over a fifth sent every line
    of its side full length: the strip got both; the dusty demo's wall beside the duct read 43 %
    over +10 %.)"""
    plan = duct_plan[0]

    def aims(seg):
        T = np.array([boom.T_base_frame(q) for q in seg.waypoints])
        return T[:, :3, 3] + SprayParams().standoff * T[:, :3, 2]

    span = bay.arch_x[1] - bay.arch_x[0]
    first = [(s, aims(s)) for s in plan.segments if isinstance(s, PassSegment) and s.layer == 0]
    left_embeds = [h for s, h in first if s.kind == "embed" and h[:, 1].mean() > 0 and h[:, 2].min() < 1.0]
    assert len(left_embeds) == 2 and all(5.0 < h[:, 2].max() < 6.5 for h in left_embeds)  # cut at the duct
    lost = [u for u in plan.bays[0].unreachable if u["kind"] == "embed" and u["z_range"][1] > 7.0]
    assert lost and all(u["area_m2"] > 0.3 for u in lost)  # more than a fifth of each pass (1.6 m^2)
    wall = [h for s, h in first if s.kind == "line" and h[:, 1].mean() > 0 and 0.5 < h[:, 2].mean() < 5.0]
    assert len(wall) >= 10 and all(np.ptp(h[:, 0]) < 0.8 * span for h in wall)


def test_lines_behind_an_obstacle_on_the_crown_lean_down_to_it(boom, bay, duct_plan):
    """The lines behind the duct, which no pose within the allowed angle and no lean up the wall
    reaches clear of it, lean down from above it (thirteenth session; over 0.5 m^2 of this bay and
    0.31-0.38 m^2 of each dusty demo bay were left unsprayed before). The trajectory verifies."""
    from scipy.spatial import cKDTree

    plan = duct_plan[0]
    p = SprayParams()
    assert plan.bays[0].unreachable_m2 == 0.0
    tree = cKDTree(bay.points)
    down = []
    for s in plan.segments:
        if isinstance(s, PassSegment) and s.kind == "line" and s.lean_deg > p.max_angle_deg:
            T = np.array([boom.T_base_frame(q) for q in s.waypoints])
            u = -T[:, :3, 2]  # from the aim point toward the nozzle
            aim = T[:, :3, 3] - p.standoff * u
            n = bay.normals[tree.query(aim)[1]]
            lean = u - np.sum(u * n, axis=1, keepdims=True) * n
            if np.mean(lean[:, 2]) < 0:  # the nozzle leans down from the normal
                down.append(aim[:, 2].mean())
    assert down and all(5.0 < z < 7.5 for z in down)
    # the bay report says which way each lean went: as many lines down as the segments show
    leaned = plan.bays[0].leaned
    assert {e["toward"] for e in leaned} <= {"up", "down"}
    lines_down = [e for e in leaned if e["kind"] == "line" and e["toward"] == "down"]
    assert 0 < len(lines_down) <= len(down)
    assert all(5.0 < e["z_range"][0] and e["z_range"][1] < 7.5 for e in lines_down)
    rep = verify(plan.trajectory, boom, bay.points, bay.normals, geometry_stride=3)
    assert rep.ok, rep.summary()


def test_the_bay_report_counts_the_detours_and_their_time(duct_plan):
    """Each move that went round the duct is counted in its bay's report with its time (part
    of the time between passes), and the report page shows them in the time budget."""
    from sprayplan.report import _leaned_text

    plan, cases, _ = duct_plan
    taken = [sum(m.duration for m in moves) for _, moves in cases if moves]
    b = plan.bays[0]
    assert b.detours == len(taken) > 0
    assert b.detour_s == pytest.approx(sum(taken), abs=1e-2)
    assert b.detour_s < b.time_s - b.spray_time_s
    assert b.as_dict()["detours"] == b.detours
    assert "down the wall" in _leaned_text(b.as_dict()["leaned"])


def test_no_rig_move_is_suggested_for_rock_behind_an_obstacle(boom, bay, duct_plan):
    """What lies behind the duct no rig move reaches within the allowed angle: the nozzle or
    boom would be in the duct. The suggestion's reach test keeps off the cloud too (it had said
    "move the rig")."""
    from kinematics.ik import NozzleIK
    from planner.clearance import Clearance
    from planner.plan import _suggest_rig_shift

    cloud = Clearance(boom, duct_plan[2], cap=SprayParams().keep_off + 0.1)  # as the planner builds it
    behind = (bay.points[:, 1] > 0) & (np.abs(bay.points[:, 2] - 6.1) < 0.15) & \
        (np.abs(bay.points[:, 0] - bay.points[:, 0].mean()) < 0.2)
    assert behind.sum() >= 3
    ik = NozzleIK(boom, position_tol=1e-6, axis_tol=1e-6, limit_margin=0.015)
    text, shift = _suggest_rig_shift(ik, bay.points[behind], bay.normals[behind], np.array([1.0, 0.0, 0.0]),
                                     SprayParams(), cloud)
    assert shift is None and text.startswith("no rig position")


def test_the_strip_beside_an_embed_pass_that_the_limits_slow_is_left_wider(boom, bay, planned, monkeypatch):
    """An embed pass slowed by the joint limits lays more per metre of arch than the strip the
    first layer's lines leave it: they leave that much more, (1 - rebound) Q (1/v - 1/v0) / layer
    wider (large_overbreak's embed passes ran at 0.21-0.26 m/s of 0.3; the strips beside them
    read 110-116 mm). Here every embed pass is made to run at 70 % of its speed."""
    import planner.plan as plan_mod

    def slowed(surface, Q, speed, lim, area_id, kind, layer):
        return pass_segment(surface, Q, 0.7 * speed if kind == "embed" else speed, lim, area_id, kind, layer)

    monkeypatch.setattr(plan_mod, "pass_segment", slowed)
    slow = plan_areas([bay], boom, SprayParams())
    p = SprayParams()
    assert any(s["kind"] == "embed" for s in slow.bays[0].slowed)

    def wall_lines(plan, layer):
        out = []
        for s in plan.segments:
            if isinstance(s, PassSegment) and s.kind == "line" and s.layer == layer:
                T = np.array([boom.T_base_frame(q) for q in s.waypoints])
                h = T[:, :3, 3] + p.standoff * T[:, :3, 2]
                if 1.0 < h[:, 2].mean() < 5.0:
                    out.append(np.ptp(h[:, 0]))
        return np.array(out)

    v0 = p.embed_speed / (1 + p.seam_embed_factor)  # both arches end this job
    extra = (1 - p.rebound) * p.flow_rate_m3_s * (1 / (0.7 * v0) - 1 / v0) / p.layer_thickness
    before, after = wall_lines(planned, 0), wall_lines(slow, 0)
    assert len(before) == len(after) > 10
    cap = before / 3  # at most a third of a line at each end
    assert np.allclose(before - after, 2 * np.minimum(extra, cap), atol=2 * p.sample_step)
    assert np.allclose(wall_lines(planned, 1), wall_lines(slow, 1))  # the second layer runs arch to arch


def test_clearance_skips_only_points_farther_than_its_cap(boom):
    """The voxel grid that spares the Kd-tree the boom's far points gives the tree's answer."""
    from planner.clearance import Clearance

    rng = np.random.default_rng(0)
    bay = synth_bay(10.075, 10.925, 0, seed=0)
    lo, hi = boom.limits.lower, boom.limits.upper
    Q = lo + (hi - lo) * rng.random((1500, len(lo)))
    for cap in (0.4, 1.5):
        fast, plain = Clearance(boom, bay.points, cap=cap), Clearance(boom, bay.points, cap=cap)
        plain._grid = None
        c_fast, who_fast = fast.of(Q)
        c_plain, who_plain = plain.of(Q)
        assert np.array_equal(c_fast, c_plain) and who_fast == who_plain
        assert 0.02 < np.mean(c_plain < cap) < 0.98  # near and far configurations both checked
    # a lone point a hair inside the cap of the nozzle, every way round, is searched and found
    noz = Clearance(boom, bay.points, cap=0.4).points(Q[0])[0]
    for u in rng.normal(size=(20, 3)):
        one = Clearance(boom, np.array([noz + u / np.linalg.norm(u) * (0.56 - 1e-3)]), cap=0.4)
        assert one.cap == pytest.approx(0.56)  # 0.4 and the largest shape radius, 0.16
        assert one._near(noz[None])[0]
        assert one.tree.query(noz)[0] < one.cap


@pytest.mark.slow  # 20-27 s on a 2-core machine (fourteenth session)
def test_skip_out_of_tolerance_turns_the_spray_off_over_a_rock_boss_and_the_plan_verifies(boom, bay, planned):
    """A 15 cm rock boss on a wall: the samples over its edge would leave the standoff band."""
    from dataclasses import replace

    from scipy.spatial import cKDTree

    from planner.plan import _leaned_intervals, _skip_out_of_tolerance
    from planner.verify import surface_stats

    P = bay.points.copy()
    boss = (P[:, 1] > 0) & (P[:, 2] > 1.0) & (P[:, 2] < 2.0) & (P[:, 0] > 10.35) & (P[:, 0] < 10.65)
    P[boss] += 0.15 * bay.normals[boss]
    rough = replace(bay, points=P)
    res = plan_areas([rough], boom, SprayParams(skip_out_of_tolerance=True))
    rep = verify(res.trajectory, boom, rough.points, rough.normals)  # every sample
    assert rep.ok, rep.summary()
    b = res.bays[0]
    assert b.out_of_tolerance, "the boss's edge is out of the standoff band (measured: 12 of every 3rd sample)"
    for part in b.out_of_tolerance:  # all of it at the boss
        assert 10.25 < part["x_range"][0] <= part["x_range"][1] < 10.75
        assert 0.8 < part["z_range"][0] <= part["z_range"][1] < 2.2
    assert 0 < b.unreachable_m2 < 0.2
    assert b.lower_bound_s == pytest.approx(SprayParams().lower_bound_s(b.area_m2 - b.unreachable_m2), abs=1e-2)
    # the spray time left on (segment times against whole samples: within a sample per segment)
    on_s = np.count_nonzero(res.trajectory.spray_on) * res.trajectory.dt
    assert abs(b.spray_time_s - on_s) < 0.005 * on_s
    # on the smooth bay nothing is turned off
    tr = planned.trajectory
    tree = cKDTree(bay.points)
    geo = (tree, bay.points, bay.normals, *surface_stats(tree, bay.points, 0.15))
    seg_of = np.clip(np.searchsorted(np.cumsum([s.duration for s in planned.segments]), tr.time_from_start,
                                     side="right"), 0, len(planned.segments) - 1)
    spray, reports = _skip_out_of_tolerance(boom, tr.positions, tr.spray_on, seg_of, list(planned.segments),
                                            _leaned_intervals(planned.segments), SprayParams(), geo,
                                            list(planned.bays))
    assert np.array_equal(spray, tr.spray_on) and reports == list(planned.bays)


def test_a_pass_with_a_stretch_out_of_reach_keeps_both_runs_to_the_sample(boom, bay):
    """Probing ahead over samples no IK start reaches finds the next run from its first sample."""
    from kinematics import NozzleIK
    from planner.plan import _nozzle_targets, _solve_pass

    params = SprayParams()
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    line = [p for p in raster_passes(0, surf, (10.075, 10.925), params) if p.kind == "line"][60]  # a crown line
    O, A = _nozzle_targets(line, params.standoff, 0.0, np.zeros(3))
    n = len(O)
    a, b = 13, 27  # 14 samples (28 cm) out of reach: 30 m up
    O = O.copy()
    O[a:b, 2] += 30.0
    ik = NozzleIK(boom, position_tol=1e-6, axis_tol=1e-6, limit_margin=0.015)
    runs = _solve_pass(ik, O, A, None, 0.05)
    assert [(r[0], r[1]) for r in runs] == [(0, a), (b, n)]
    for s0, s1, Q in runs:  # every sample of each run solved, continuous
        assert len(Q) == s1 - s0
        assert np.max(np.abs(np.diff(Q, axis=0))) <= 0.05
        for k in (0, len(Q) - 1):
            T = boom.T_base_frame(Q[k])
            assert np.linalg.norm(T[:3, 3] - O[s0 + k]) < 1e-5


def test_a_slowed_embed_stretch_widens_the_strip_beside_it_only(boom, bay, planned, monkeypatch):
    """An embed stretch the joint limits slow lays more along its arch, so the first-layer lines
    beside it leave that arch more room, but only the lines whose part of the profile it covers
    (within half a line pitch). Until the nineteenth session one slowed stretch widened the strip
    along the whole side: on the dusty scene's seed-6 rock three short stretches by the duct cut
    every first-layer line of the middle bay's duct-side wall by 0.14 m at both ends, and the bay
    read 66.7 % within +-10 % before the touch-up (90.6 % since). Here every embed pass is cut in
    two at z 4 m and the upper stretch of the +y wall's runs at 0.6 of its speed."""
    import planner.plan as plan_mod
    from planner.plan import _slowed_extra_at

    stretches = [(5.6, 5.9, 0.10), (6.5, 6.9, 0.14)]
    assert _slowed_extra_at(stretches, 2.0, 0.19) == 0.0  # the wall below: its lines keep their length
    assert _slowed_extra_at(stretches, 5.7, 0.19) == pytest.approx(0.10)
    assert _slowed_extra_at(stretches, 6.0, 0.19) == pytest.approx(0.10)  # within half a pitch of it
    assert _slowed_extra_at(stretches, 6.2, 0.19) == 0.0  # between the two
    assert _slowed_extra_at([(5.6, 6.6, 0.10), (6.5, 6.9, 0.14)], 6.55, 0.19) == pytest.approx(0.14)  # the most
    assert _slowed_extra_at([], 6.0, 0.19) == 0.0

    real_runs, real_segment = plan_mod._keep_off_runs, plan_mod.pass_segment
    split_z = 4.0

    def runs_cut(sol, *a, **kw):
        out = []
        for s0, s1, Q in real_runs(sol, *a, **kw):
            if s1 - s0 > 150:  # an embed pass along the profile (lines are about 50 samples)
                m = (s0 + s1) // 2
                out += [(s0, m, Q[: m - s0]), (m, s1, Q[m - s0:])]
            else:
                out.append((s0, s1, Q))
        return out

    def slow_upper(surface, Q, speed, *a, **kw):
        upper = kw.get("kind", a[2] if len(a) > 2 else None) == "embed" and surface[:, 1].mean() > 0 \
            and surface[:, 2].mean() > split_z
        return real_segment(surface, Q, 0.6 * speed if upper else speed, *a, **kw)

    monkeypatch.setattr(plan_mod, "_keep_off_runs", runs_cut)
    monkeypatch.setattr(plan_mod, "pass_segment", slow_upper)
    cut = plan_areas([bay], boom, SprayParams())
    assert any(s["kind"] == "embed" for s in cut.bays[0].slowed)

    def first_layer_lines(plan):
        out = []
        for seg in plan.segments:
            if isinstance(seg, PassSegment) and seg.kind == "line" and seg.layer == 0:
                T = np.array([boom.T_base_frame(q) for q in seg.waypoints])
                aim = T[:, :3, 3] + SprayParams().standoff * T[:, :3, 2]
                if aim[:, 1].mean() > 3.0:  # the +y wall
                    out.append((float(aim[:, 2].mean()), float(np.ptp(aim[:, 0]))))
        return sorted(out)

    before, after = first_layer_lines(planned), first_layer_lines(cut)
    assert len(before) == len(after) > 6
    low = [(b, a) for b, a in zip(before, after, strict=True) if b[0] < 2.5]
    shorter = [(b, a) for b, a in zip(before, after, strict=True) if a[1] < b[1] - 0.05]
    assert low and len(shorter) >= 3
    # below the slowed stretch the lines keep their length; beside it they leave its arch more
    assert all(a[1] == pytest.approx(b[1], abs=0.02) for b, a in low), low
    assert all(b[0] > split_z for b, _ in shorter), shorter


def test_a_bay_whose_profile_is_off_the_jobs_median_is_reported(planned):
    """The bays of one job share a cross-section: one whose fitted profile is more than 5 % off
    the job's median (dusty seed 6: a duct's face in the middle bay's points, 23.24 m against
    21.42-21.48) is listed, for a check before spraying. Fewer than three bays: nothing to compare."""
    import dataclasses

    from planner.plan import PlanResult

    b = planned.bays[0]
    assert 21.0 < b.profile_length_m < 21.7  # the synthetic bay's design line, 21.14 m, plus its rock
    bays = tuple(dataclasses.replace(b, area_id=k, profile_length_m=v)
                 for k, v in enumerate([21.48, 23.24, 21.42, 21.45]))
    job = PlanResult(planned.trajectory, bays)
    assert job.profile_outliers() == [{"area_id": 1, "profile_length_m": 23.24, "median_m": 21.465,
                                       "ratio": pytest.approx(1.0827, abs=1e-4)}]
    assert PlanResult(planned.trajectory, bays[:2]).profile_outliers() == []
    assert job.profile_outliers(tol=0.1) == []

