"""Seam touch-up passes along the arches that end a job, and joining trajectories."""

import numpy as np
import pytest

from kinematics import BadInput
from planner import SprayParams, fit_surface, plan_areas, verify
from planner.coverage import deposit, nozzle_poses
from planner.seams import job_end_arches, plan_seam_passes, seam_passes, seam_raster
from tests.planner_data import synth_bay


@pytest.fixture(scope="module")
def job(boom):
    """One bay, both of its arches ending the job, planned with the defaults."""
    bay = synth_bay(10.075, 10.925)
    return bay, plan_areas([bay], boom, SprayParams())


def _strip(bay, traj, robot, p, x_arch, inward, extra=None):
    """Thickness on the bay's surface from the arch's middle to 0.45 m inside it (rows, s)."""
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    rows = np.arange(0.0, 0.451, 0.05)
    s = np.arange(0.05, surf.s_range[1], 0.1)
    X, S = np.meshgrid(x_arch + inward * rows, s, indexing="ij")
    P, N = surf.sample(X.ravel(), S.ravel(), 0.15, 0.3)
    t = 0.0
    for tr in [traj] + ([extra] if extra is not None else []):
        O, A, _ = nozzle_poses(tr, robot)
        t = t + deposit(P, N, O, A, tr.dt, p.flow_rate_m3_s, p.rebound, p.sigma_ref, p.standoff)
    return t.reshape(X.shape)


def test_only_the_arches_that_end_the_job_are_seams():
    p = SprayParams()
    bays = [synth_bay(10.075 + k, 10.925 + k, k) for k in range(3)]
    surfs = [fit_surface(b.points, b.normals, b.arch_planes) for b in bays]
    ends = job_end_arches(bays, surfs, p.overrun)
    assert [(i, round(c, 3), o) for i, c, o in ends] == [(0, 10.0, -1.0), (2, 13.0, 1.0)]


def test_a_seam_pass_fills_the_strip_behind_the_flange_the_comb_leaves_thin(boom, job):
    bay, res = job
    p = SprayParams()
    O, A, _ = nozzle_poses(res.trajectory, boom)
    seams = seam_passes([bay], O, A, res.trajectory.dt, p)
    assert sorted(s.outward for s in seams) == [-1.0, 1.0]  # both arches end this job
    for s in seams:
        # the comb's edge lays about two thirds of the target at the arch's middle
        assert 15 < s.lack_mm < 50, s
        assert s.within_after > s.within_before + 0.1, s
        assert p.min_speed <= s.speed <= p.max_speed
        assert (s.x - s.arch_x) * s.outward >= 0  # the pass runs at or outside the arch's middle
    # planned and run: the predicted gain is real on the bay's own surface, and the touch-up
    # verifies like any trajectory
    p3 = p.replace(embed_arches=False, overrun=0.0, foot_overrun_factor=0.0, spray_turnarounds=False)
    t3 = plan_areas([bay], boom, p3, raster=seam_raster(seams)).trajectory
    rep = verify(t3, boom, bay.points, bay.normals, geometry_stride=3)
    for k in ("position", "velocity", "acceleration", "jerk", "keep_off"):
        assert rep.violations[k] == 0, rep.summary()
    T = p.target_thickness
    for s in seams:
        before = _strip(bay, res.trajectory, boom, p, s.arch_x, -s.outward)
        after = _strip(bay, res.trajectory, boom, p, s.arch_x, -s.outward, t3)
        mid_before, mid_after = np.median(before[0]), np.median(after[0])
        assert mid_before < 0.85 * T and 0.9 * T <= mid_after <= 1.1 * T, (mid_before, mid_after)
        # the strip is laid to the target, not to the band's lower edge (the fastest pass within
        # a point of the best did that: the arch's middle 94.4 mm, the strip 97.3; now 103.6, 99.5)
        assert abs(mid_after - T) <= 0.05 * T and abs(np.median(after) - T) <= 0.015 * T, (mid_after, np.median(after))
        inside = lambda t: np.mean(np.abs(t - T) <= 0.1 * T)  # noqa: E731
        assert inside(after) > inside(before) + 0.1


def test_a_seam_pass_leans_only_where_the_allowed_angle_does_not_reach(boom, job):
    """Near the rig, the seam pass outside the low-x arch reaches neither wall's foot within the
    allowed angle. It leans up the wall there and nowhere else; until the sixteenth session one
    lean (15 deg) took the whole wall, 8 m of it, for the foot's sake."""
    bay, res = job
    p = SprayParams()
    O, A, _ = nozzle_poses(res.trajectory, boom)
    seams = [s for s in seam_passes([bay], O, A, res.trajectory.dt, p) if s.outward < 0]
    p3 = p.replace(embed_arches=False, overrun=0.0, foot_overrun_factor=0.0, spray_turnarounds=False)
    r3 = plan_areas([bay], boom, p3, raster=seam_raster(seams))
    b = r3.bays[0]
    assert b.unreachable_m2 == 0 and b.leaned
    assert all(e["z_range"][1] < 0.5 and e["toward"] == "up" for e in b.leaned), b.leaned
    traj = r3.trajectory
    leaned_s = sum(t1 - t0 for t0, t1, _ in traj.leaned)
    assert 0 < leaned_s < 0.1 * traj.duration, (leaned_s, traj.duration)
    Os, As, _ = nozzle_poses(traj, boom)
    aim = Os + p.standoff * As
    for side in (1.0, -1.0):  # each wall is sprayed down to its foot
        assert aim[np.sign(aim[:, 1]) == side, 2].min() < 0.1
    rep = verify(traj, boom, bay.points, bay.normals, geometry_stride=3)
    for k in ("position", "velocity", "acceleration", "jerk", "keep_off"):
        assert rep.violations[k] == 0, rep.summary()


def test_a_foot_the_job_left_thin_takes_a_speed_of_its_own(boom, job, monkeypatch):
    """The corner between an arch that ends the job and the floor can lack more than the rest of
    the strip (the job's embed pass misses a foot near the rig). That foot's stretch of the seam
    pass runs slower, on its own layer; the rest keeps the pass's speed."""
    import planner.seams as seams_mod

    bay, res = job
    p = SprayParams()
    O, A, _ = nozzle_poses(res.trajectory, boom)
    aim = O + p.standoff * A
    # the job as if it had laid half as much at the low-x arch's foot on the y > 0 wall
    corner = (aim[:, 0] < 10.25) & (aim[:, 1] > 0) & (aim[:, 2] < 0.45)
    keep = ~corner | (np.arange(len(O)) % 2 != 0)
    low = next(s for s in seam_passes([bay], O[keep], A[keep], res.trajectory.dt, p) if s.outward < 0)
    slow = [v for v in low.foot_speeds if v < low.speed]
    assert len(slow) == 1 and slow[0] < 0.9 * low.speed, low
    assert low.as_dict()["foot_speeds_m_s"] == [round(v, 4) for v in low.foot_speeds]
    monkeypatch.setattr(seams_mod, "_FOOT", 0.0)  # one speed for the whole pass
    one = next(s for s in seam_passes([bay], O[keep], A[keep], res.trajectory.dt, p) if s.outward < 0)
    assert one.foot_speeds == (one.speed, one.speed) and one.speed == low.speed
    assert low.within_after > one.within_after, (low.within_after, one.within_after)
    monkeypatch.undo()
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    passes = seam_raster([low])(bay.id, surf, bay.arch_x, p)
    feet = [q for q in passes if abs(q.speed - slow[0]) < 1e-12]
    assert len(feet) == 1 and len(passes) == 3
    foot = feet[0]
    assert foot.surface[:, 1].mean() > 0 and foot.surface[:, 2].max() < 0.7  # the y > 0 wall's foot
    assert {q.layer for q in passes if q is not foot} == {0} and foot.layer != 0
    length = np.linalg.norm(np.diff(foot.surface, axis=0), axis=1).sum()
    assert length <= low.foot + 0.05


def test_a_seam_pass_whose_planned_trajectory_would_not_even_its_strip_is_dropped(boom, job, monkeypatch):
    """A pass is chosen on the model's band at its speed; the strip is then predicted again from
    the trajectory planned for it. Run at half its speed (as where the joint limits slow a pass:
    seam passes from a 1.0 m standoff ran 0.135-0.165 m/s of 0.25 on the dusty demo and laid
    112-123 mm at the arch for about 104), it would lay twice what the strip lacks: dropped."""
    import dataclasses

    import planner.seams as seams_mod

    bay, res = job
    p = SprayParams()
    seams, t3 = plan_seam_passes([bay], boom, p, [res.trajectory])
    assert t3 is not None and len(seams) == 2
    for s in seams:  # as planned, as good as chosen (within a few points)
        assert s.dropped is None and s.within_planned > s.within_before + 0.1, s
        assert abs(s.within_planned - s.within_after) < 0.05, s
        assert s.as_dict()["planned_within_10pct"] == round(s.within_planned, 4)
    raster = seams_mod.seam_raster

    def at_half_speed(chosen):
        inner = raster(chosen)
        return lambda *a, **k: [dataclasses.replace(q, speed=0.5 * q.speed) for q in inner(*a, **k)]

    monkeypatch.setattr(seams_mod, "seam_raster", at_half_speed)
    slow, t3_slow = plan_seam_passes([bay], boom, p, [res.trajectory])
    assert t3_slow is None and len(slow) == 2
    for s in slow:
        assert s.within_planned < s.within_before + 0.02 and "would leave" in s.dropped, s
        assert s.as_dict()["dropped"] == s.dropped


def test_no_seam_pass_where_one_cannot_make_the_strip_more_even(boom, job):
    bay, res = job
    O, A, _ = nozzle_poses(res.trajectory, boom)
    # judged against half the target, the strip is already too thick: a pass only adds
    assert seam_passes([bay], O, A, res.trajectory.dt, SprayParams(target_thickness=0.05, layer_max=0.05)) == []


def test_joining_trajectories(boom, job):
    _, res = job
    t = res.trajectory
    both = t.then(t)  # it ends at rest where it starts
    assert len(both.time_from_start) == 2 * len(t.time_from_start) - 1
    assert both.duration == pytest.approx(2 * t.duration)
    assert np.array_equal(both.positions[len(t.positions):], t.positions[1:])
    assert len(t.leaned) and len(both.leaned) == 2 * len(t.leaned)  # the bay's feet are leaned
    assert both.leaned[len(t.leaned)][0] == pytest.approx(t.leaned[0][0] + t.duration)  # shifted in time
    assert verify(both, boom).violations["velocity"] == 0
    moved = type(t)(t.joint_names, t.dt, t.time_from_start, t.positions + 0.01, t.velocities, t.accelerations,
                    t.spray_on, t.spray, t.limits)
    with pytest.raises(BadInput, match="at rest where the first ends"):
        t.then(moved)
