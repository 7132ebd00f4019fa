"""The spray interlock: who triggers it, the jerk-limited stop, and resuming only on command."""

import inspect
from pathlib import Path

import numpy as np
import pytest

from kinematics.errors import BadInput
from tests.tolerances import TOL

SCENE = Path(__file__).resolve().parent.parent / "sim" / "scenes" / "person_at_wall.yaml"


@pytest.fixture(scope="module")
def sweep(boom):
    """Crown -> right wall with the spray on, timed by Ruckig, at 0.01 s."""
    from planner.timing.ruckig_move import ruckig_move
    from planner.trajectory import JointTrajectory

    crown = np.array([0.001, 0.239, 8.673, 0.000, -1.332])
    wall = np.array([-0.123, 0.081, 8.485, 1.581, -1.448])
    z = np.zeros(5)
    move = ruckig_move(boom.limits, (crown, z, z), (wall, z, z))
    t = np.arange(0.0, move.duration, 0.01)
    p, v, a = move.evaluate(t)
    return JointTrajectory(boom.limits.names, 0.01, t, p, v, a, np.ones(len(t), bool))


def _person(scene_path=SCENE):
    import sim

    scene = sim.load_scene(scene_path)
    return np.array([o.position for o in scene.obstacles if o.kind == "person"])


def _within_limits(traj, limits):
    slack = 1 + TOL["interlock_limit_rel"]
    dt = traj.dt
    fd_v = np.abs(np.diff(traj.positions, axis=0)) / dt
    fd_a = np.abs(np.diff(traj.velocities, axis=0)) / dt
    fd_j = np.abs(np.diff(traj.accelerations, axis=0)) / dt
    return (np.all(fd_v <= limits.velocity * slack) and np.all(fd_a <= limits.acceleration * slack)
            and np.all(fd_j <= limits.jerk * slack) and np.all(np.abs(traj.velocities) <= limits.velocity * slack))


def test_person_at_the_wall_stops_the_spray_within_limits(boom, sweep):
    from planner.interlock import InterlockConfig, apply_interlock, person_clearance

    people = _person()
    res = apply_interlock(sweep, boom, people)
    assert res.stopped and res.reason == "cone" and res.person == 0
    k = res.cut_index
    cone, boom_d = person_clearance(boom, sweep.positions[k], people[0])
    assert min(cone, boom_d) < InterlockConfig().radius
    if k:  # the sample before was still clear
        assert min(person_clearance(boom, sweep.positions[k - 1], people[0])) >= InterlockConfig().radius
    tr = res.trajectory
    assert np.array_equal(tr.positions[:k + 1], sweep.positions[:k + 1])
    assert not tr.spray_on[k:].any() and tr.spray_on[:k].all()
    assert np.abs(tr.velocities[-1]).max() < 1e-9 and np.abs(tr.accelerations[-1]).max() < 1e-9
    assert _within_limits(tr, boom.limits)
    assert res.stop_duration > 0 and tr.duration < sweep.duration + res.stop_duration + 1.0 + 1e-9
    assert res.to_dict()["stopped"] is True


def test_nobody_near_means_no_stop_and_later_arrivals_count_from_their_time(boom, sweep):
    from planner.interlock import apply_interlock

    far = apply_interlock(sweep, boom, [[2.0, 4.0, 0.0]])
    assert not far.stopped and far.trajectory is sweep
    late = apply_interlock(sweep, boom, _person(), appear=[sweep.duration * 0.9])
    early = apply_interlock(sweep, boom, _person())
    assert late.cut_time >= sweep.duration * 0.9 - 1e-9 and late.cut_time > early.cut_time
    none = apply_interlock(sweep, boom, np.zeros((0, 3)))
    assert not none.stopped
    with pytest.raises(BadInput):
        apply_interlock(sweep, boom, _person(), appear=[0.0, 1.0])


def test_radius_is_configurable(boom, sweep):
    from planner.interlock import InterlockConfig, apply_interlock

    tight = apply_interlock(sweep, boom, _person(), InterlockConfig(radius=0.3))
    wide = apply_interlock(sweep, boom, _person(), InterlockConfig(radius=3.0))
    assert wide.stopped and (not tight.stopped or tight.cut_time > wide.cut_time)
    with pytest.raises(BadInput):
        InterlockConfig(radius=-1.0)


def test_resume_only_on_command_returns_onto_the_plan(boom, sweep):
    from planner.interlock import apply_interlock, resume

    res = apply_interlock(sweep, boom, _person())
    held = res.trajectory
    assert np.allclose(held.positions[-10:], held.positions[-1])  # it stays stopped
    back = resume(sweep, res, boom.limits)
    k = res.cut_index
    n_tail = len(sweep.positions) - (k + 1)
    assert np.allclose(back.positions[-n_tail:], sweep.positions[k + 1:])
    assert np.array_equal(back.spray_on[-n_tail:], sweep.spray_on[k + 1:])
    assert np.allclose(back.positions[-n_tail - 1], sweep.positions[k], atol=1e-9)
    assert _within_limits(back, boom.limits)


def test_stops_use_state_to_state_ruckig_only():
    import importlib

    import planner.interlock as il

    rm = importlib.import_module("planner.timing.ruckig_move")

    src = inspect.getsource(il) + inspect.getsource(rm)
    assert "intermediate_positions" not in src
    # the stop brakes through the shared Ruckig call's velocity interface
    assert "ruckig_trajectory(limits, state, None" in inspect.getsource(il)
    assert "ControlInterface.Velocity" in inspect.getsource(rm)


def test_planned_leans_follow_the_cut_and_the_resume(boom, sweep):
    from planner.interlock import apply_interlock, resume
    from planner.trajectory import JointTrajectory

    T = sweep.duration
    leaned = ((0.0, 0.2 * T, 15.0), (0.8 * T, T, 25.0))
    traj = JointTrajectory(sweep.joint_names, sweep.dt, sweep.time_from_start, sweep.positions, sweep.velocities,
                           sweep.accelerations, sweep.spray_on, leaned=leaned)
    res = apply_interlock(traj, boom, _person())
    t_cut = res.trajectory.time_from_start[res.cut_index]
    assert all(b <= t_cut + 1e-9 for _, b, _ in res.trajectory.leaned)  # nothing after the cut
    back = resume(traj, res, boom.limits)
    shift = back.duration - T  # the stop, the hold and the way back
    late = [iv for iv in back.leaned if iv[2] == 25.0]
    assert late and late[-1][1] == pytest.approx(T + shift)
