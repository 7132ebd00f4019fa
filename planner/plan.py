"""Plan spray areas into one verified-ready joint trajectory.

For each bay: fit its surface, lay the raster passes, place the nozzle at the standoff along
the smoothed normal (leaning toward the boom mount, up to ``max_angle_deg``, only where the
boom cannot be perpendicular), solve IK along each pass warm-started from the previous one,
time each pass at its constant speed, and join everything with time-optimal Ruckig moves.
Parts that cannot be reached are reported with their area and place, and a rig position
from which they could be reached is suggested.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput, SprayplanError, Unreachable
from kinematics.ik import NozzleIK
from kinematics.robot import Robot
from perception.area import SprayArea
from planner.clearance import Clearance
from planner.params import SprayParams
from planner.raster import SprayPass, raster_passes
from planner.surface import ProfileSurface, fit_surface
from planner.timing import PassSegment, Segment, can_stop, pass_segment, ruckig_move, sample_segments
from planner.trajectory import JointTrajectory
from planner.verify import planned_lean, pose_geometry, surface_stats

__all__ = ["BayReport", "PlanResult", "area_from_surface", "plan_areas"]

# Embed passes lean into the gap behind the flange by this share of max_angle_deg (3 deg), so
# that a perceived normal a few degrees off (2-3 deg median, 4-5 deg at the 90th percentile on
# the demo's near bays, up to 15 deg on its far crown) still keeps the jet within the allowed
# angle: at 0.8, 29-30 % of the demo's embed samples met the true rock over 10 deg; at 0.5,
# 494 embed samples (0.7 % of the spray), most of the demo's 0.9 % over the angle; at 0.3, 0.4 %
# of all samples, with the lining unchanged within 0.2 points (measured, seventh session).
_EMBED_LEAN = 0.3


# a bay whose fitted profile differs from the job's median by more than this is reported
PROFILE_TOL = 0.05


@dataclass(frozen=True)
class BayReport:
    """What was planned for one bay.

    Attributes:
        area_id: the bay.
        area_m2: the bay's lining area [m^2]: profile length x (arch-to-arch width plus half
            of each arch's flange, which the lines run over), so that bays tile the lining.
        lower_bound_s: physical least spray time of the reachable part of the bay [s].
        time_s: trajectory time spent on this bay, moves into it included [s].
        spray_time_s: spray-on time [s].
        efficiency: lower_bound_s / time_s.
        passes: number of spray passes planned.
        unreachable: parts skipped: {"area_m2", "x_range", "s_range", "z_range", "kind"}; a line's
            area_m2 is its lost length x the line spacing (one layer's share).
        unreachable_m2: the bay's area left unsprayed (lost line area averaged over layers).
        max_angle_deg: largest spray angle off the normal used [deg].
        leaned: parts sprayed beyond the allowed angle because nothing closer to the normal
            reaches them: {"kind", "angle_deg", "toward", "area_m2", "x_range", "z_range"};
            toward: "up" (the nozzle raised, aiming up the wall) or "down" (lowered onto the rock
            from above, behind an obstacle on the crown's side).
        slowed: passes slowed below their speed by joint limits: {"requested", "speed", "kind"}.
        skipped: why reachable runs were skipped (a move across a joint limit or the surface).
        suggestion: where the rig could stand to reach the skipped parts, or "".
        rig_shift_m: that move along the rig's x axis [m] (None: no suggestion, or none within 4 m).
        unobserved_m2: the part of the bay planned on no data: where a footprint (2 sigma_ref
            around the surface) holds fewer than 3 of the area's points, the surface there is
            bridged along the profile, not measured (on the demo, the far bay's crown, which no
            ring of the LiDAR reaches). A rescan from another pose would see it.
        unobserved_z: [lowest, highest] z of that part [m], [] when none.
        out_of_tolerance: with ``skip_out_of_tolerance``, the stretches where the spray was
            turned off because the jet would leave the verifier's tolerances on the surface:
            {"kind", "samples", "area_m2", "x_range", "z_range"}; their line and turnaround
            area (length x spacing, a layer's share) is counted in ``unreachable_m2``.
        detours, detour_s: the moves into this bay's passes that went round the keep-off cloud
            (or a joint limit) through rest poses instead of straight (``_detour``), and their
            time [s], part of ``time_s`` less ``spray_time_s``.
        profile_length_m: the fitted profile's length, foot to foot [m] (``PlanResult.profile_outliers``).

    """

    area_id: int
    area_m2: float
    lower_bound_s: float
    time_s: float
    spray_time_s: float
    efficiency: float
    passes: int
    unreachable: tuple = ()
    unreachable_m2: float = 0.0
    max_angle_deg: float = 0.0
    slowed: tuple = ()
    skipped: tuple = ()
    suggestion: str = ""
    leaned: tuple = ()
    unobserved_m2: float = 0.0
    unobserved_z: tuple = ()
    rig_shift_m: float | None = None
    out_of_tolerance: tuple = ()
    detours: int = 0
    detour_s: float = 0.0
    profile_length_m: float = 0.0

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class PlanResult:
    """A planned job: the trajectory, per-bay reports, and the segments it was sampled from."""

    trajectory: JointTrajectory
    bays: tuple[BayReport, ...]
    segments: tuple = field(repr=False, default=())

    @property
    def total_time_s(self) -> float:
        """Whole trajectory time [s]."""
        return self.trajectory.duration

    @property
    def efficiency(self) -> float:
        """Sum of lower bounds over the total trajectory time."""
        return sum(b.lower_bound_s for b in self.bays) / max(self.total_time_s, 1e-9)

    def profile_outliers(self, tol: float = PROFILE_TOL) -> list[dict]:
        """Bays whose profile is more than ``tol`` longer or shorter than the job's median.

        The bays of one job share a cross-section, so their fitted profiles agree to a percent
        or two (the five demo scenes: within 1.5 %; on other seeds of them up to 2.8 %). One that
        does not was most likely fitted to something that is not the lining, or to part of it: on
        the dusty scene with seed 6 perception let a ventilation duct's face into the middle bay,
        whose profile read 23.24 m against 21.42 and 21.48 beside it, so its area read 8 % over
        its rock's and the plan sprayed 940 s into it for a bound of 857 s. Needs three bays or
        more; each entry: ``area_id``, ``profile_length_m``, ``median_m``, ``ratio``.
        """
        lengths = [b.profile_length_m for b in self.bays if b.profile_length_m > 0]
        if len(lengths) < 3:
            return []
        med = float(np.median(lengths))
        return [{"area_id": b.area_id, "profile_length_m": b.profile_length_m, "median_m": round(med, 3),
                 "ratio": round(b.profile_length_m / med, 4)}
                for b in self.bays if b.profile_length_m > 0 and abs(b.profile_length_m / med - 1) > tol]


def _arch_coordinates(area: SprayArea, surf: ProfileSurface) -> tuple[float, float]:
    """Coordinates along the surface axis of the two bounding arch planes [m]."""
    c = area.points.mean(axis=0)
    xs = []
    for n, d in zip(area.arch_planes[:, :3], area.arch_planes[:, 3], strict=True):
        den = n @ surf.axis
        if abs(den) < 1e-6:
            raise BadInput(f"spray area {area.id}", "an arch plane is parallel to the tunnel axis")
        t = -(n @ c + d) / den
        xs.append(float(c @ surf.axis + t))
    return min(xs), max(xs)


def area_from_surface(points: np.ndarray, normals: np.ndarray, area_id: int = 0,
                      arch_x: tuple[float, float] | None = None, frame: str = "base_link",
                      margin: float = 0.0) -> SprayArea:
    """A spray area from any surface (``plan --surface``): bounded by planes across its axis.

    The planes are arch centre planes: at ``arch_x``, or without it ``margin`` outside the
    points (the planner's ``overrun``, so that the lines reach the surface's edges as they
    reach an arch's flange face).

    Without ``arch_x`` the axis is the direction the normals vary least along (the tunnel
    axis of a tunnel section, the horizontal of a flat panel) and the planes bound the
    points; the normals are flipped where needed to face the rig's base (the origin).
    """
    P = np.asarray(points, float)
    N = np.asarray(normals, float)
    N = N / np.linalg.norm(N, axis=1, keepdims=True)
    if arch_x is not None:
        axis = np.array([1.0, 0, 0])
    else:
        evals, evecs = np.linalg.eigh(N.T @ N / len(N))
        if evals[1] < 0.2 * evals[2]:  # normals vary in one direction only or not at all
            # (their signs do not matter to the axis: the mean of the sign-agnostic principal
            # direction, not of normals that may face either way)
            axis = np.cross(evecs[:, 2], [0.0, 0.0, 1.0])
            if np.linalg.norm(axis) < 1e-6:
                axis = evecs[:, 0]
        else:
            axis = evecs[:, 0]
        axis /= np.linalg.norm(axis)
        if axis @ np.array([1.0, 0.3, 0.1]) < 0:
            axis = -axis
    # Face the base across the axis: a section metres ahead of the base along the tunnel
    # would otherwise be oriented by its normals' small axial parts (on the real mine section
    # 10.5 m ahead, 12 % of the normals, most on the rough lower walls, faced into the rock).
    to_base = -P - np.outer(-P @ axis, axis)
    N[np.sum(N * to_base, axis=1) < 0] *= -1
    x = P @ axis
    lo, hi = (float(x.min()) - margin, float(x.max()) + margin) if arch_x is None else arch_x
    planes = np.array([[*axis, -lo], [*axis, -hi]])
    if arch_x is None:
        return SprayArea(area_id, P, N, (lo, hi), planes, 1.0, frame)
    sel = (x >= lo) & (x <= hi)
    return SprayArea(area_id, P[sel], N[sel], (lo, hi), planes, 1.0, frame)


def _nozzle_targets(sp: SprayPass, standoff: float, tilt: float, mount: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Nozzle positions and spray axes for a pass, leaning ``tilt`` [rad] off the normal."""
    N = sp.normals
    lean = np.broadcast_to(np.asarray(sp.tilt_dir, float), N.shape).copy()
    if not np.any(lean):
        lean = mount - sp.surface
    lean = lean - np.sum(lean * N, axis=1, keepdims=True) * N
    nrm = np.linalg.norm(lean, axis=1, keepdims=True)
    lean = np.where(nrm > 1e-9, lean / np.maximum(nrm, 1e-12), 0.0)
    u = math.cos(tilt) * N + math.sin(tilt) * lean
    # embed passes aim past the flange: the nozzle sits on the bay side, spraying toward the arch
    if np.any(sp.tilt_dir):
        u = math.cos(tilt) * N - math.sin(tilt) * lean
    return sp.surface + standoff * u, -u


_PROBE_STEP = 4  # samples to step ahead after one that no IK start reaches, outside a run


def _solve_pass(ik: NozzleIK, O_noz: np.ndarray, A: np.ndarray, q_prev: np.ndarray | None,
                max_jump: float) -> list[tuple[int, int, np.ndarray]]:
    """Reachable runs of a pass: (start, end exclusive, Q). Tries the fast path first."""
    try:
        # The pass starts a line spacing or more from where the boom is: its first target is
        # solved warm-started from there (the same branch), then the path from that solution.
        q_start = q_prev
        if q_prev is not None:
            q_start = ik.solve(O_noz[0], A[0], q0=q_prev, restarts=0, pick="first").q
        sol = ik.solve_path(O_noz, A, q0=q_start, max_jump=max_jump)
        return [(0, len(O_noz), sol.q)]
    except Unreachable:
        pass
    runs = []
    cur: list[np.ndarray] = []
    start = 0
    q = q_prev
    n = len(O_noz)
    i = 0
    failed = -1  # the last sample no start reached, outside a run
    while i < n:
        try:
            res = ik.solve(O_noz[i], A[i], q0=q, restarts=0 if cur else 6,
                           pick="first" if cur else "margin")
            ok = not cur or np.max(np.abs(res.q - cur[-1])) <= max_jump
        except Unreachable:
            ok = False
        if ok and not cur and i - failed > 1 and failed >= 0:
            # found by probing ahead: the samples back to the last failed one, warm-started
            # from here (the boom's IK has one solution per branch: the same joints)
            back = [res.q]
            for b in range(i - 1, failed, -1):
                try:
                    rb = ik.solve(O_noz[b], A[b], q0=back[-1], restarts=0, pick="first")
                except Unreachable:
                    break
                if np.max(np.abs(rb.q - back[-1])) > max_jump:
                    break
                back.append(rb.q)
            start = i - len(back) + 1
            cur = back[::-1]
            q = res.q
            i += 1
            continue
        if ok:
            if not cur:
                start = i
            cur.append(res.q)
            q = res.q
            i += 1
            continue
        if cur:
            runs.append((start, i, np.array(cur)))
            cur = []
            i += 1
            continue
        # outside a run and no start reaches sample i: probe _PROBE_STEP samples ahead (a foot
        # out of reach is many samples long; every sample tried from every start cost a
        # sixth of a bay's planning)
        failed = i
        i += 1 if i + 1 >= n else min(_PROBE_STEP, n - 1 - i)
    if cur:
        runs.append((start, n, np.array(cur)))
    return [r for r in runs if r[1] - r[0] >= 5]


def _keep_off_runs(runs: list, clearance: Clearance, keep_off: float, margin: float = 0.04) -> list:
    """Split runs where the nozzle or boom would come closer than ``keep_off`` to the surface.

    A run also ends only where ``margin`` [m] more is free: the boom is still moving there,
    and the braking or turning move that follows must not carry it into the rock.
    """
    out = []
    for s0, _s1, Q in runs:
        idx = np.unique(np.r_[np.arange(0, len(Q), 5), len(Q) - 1])
        c, _ = clearance.of(Q[idx])
        c_all = np.interp(np.arange(len(Q)), idx, c)
        ok = np.interp(np.arange(len(Q)), idx, (c >= keep_off).astype(float)) > 0.999
        roomy = c_all >= keep_off + margin
        for k1, j1 in _spans(ok):
            while k1 < j1 and not roomy[k1]:
                k1 += 1
            while j1 > k1 and not roomy[j1 - 1]:
                j1 -= 1
            if j1 - k1 >= 5:
                out.append((s0 + k1, s0 + j1, Q[k1:j1]))
    return out


def _move_clear(move: Segment, clearance: Clearance, keep_off: float) -> bool:
    """Whether a move keeps nozzle and boom ``keep_off`` from the surface (checked every 0.1 s)."""
    t = np.linspace(0.0, move.duration, max(int(move.duration / 0.1), 1) + 1)
    q, _, _ = move.evaluate(t)
    c, _ = clearance.of(q)
    return bool(np.all(c >= keep_off))


DETOUR_SEED = 0
DETOUR_SAMPLES = 256
DETOUR_TRIES = 24


def _detour(lim, prismatic: Sequence[bool], state: tuple, target: tuple, safe: np.ndarray | None,
            clearance: Clearance, keep_off: float, area_id: int, kind: str) -> list[Segment] | None:
    """The quickest move from ``state`` to ``target`` through a rest pose that keeps off the surface.

    Called where the direct time-optimal move does not (or would cross a joint limit). Tried,
    each chained state to state (from speed, braking to rest first where the first leg would
    swing into the rock): braking and then the direct move; through one rest pose, the two
    ends' joint midpoint or either end, with the telescope pulled in 0 to 2 m short of the
    shorter of the two ends; one end's first joints with the other's last (turn the wrist, then
    swing, or the other way round); pulled in, swung and pushed out again through two rest
    poses; or the rest pose in the middle of the section (``safe``); then, since the fourteenth
    session, rest poses drawn at random (seeded), the ``DETOUR_TRIES`` quickest of
    ``DETOUR_SAMPLES`` by their rest-to-rest time (``_rest_time``). Until the thirteenth session
    only the middle pose was tried, a long swing to the section's centre and back (dusty demo:
    4-8 s where the direct move takes 1.2 s, around the duct's keep-off; docs/planner.md).
    Returns None when none is clear.
    """
    zero = np.zeros(len(lim.names))
    q0, q1 = np.asarray(state[0], float), np.asarray(target[0], float)
    pad = 0.015 * (lim.upper - lim.lower)
    lo, hi = lim.lower + pad, lim.upper - pad
    tele = np.asarray(prismatic, bool)

    def pulled(base: np.ndarray, pull: float) -> np.ndarray:
        v = base.copy()
        v[tele] = np.minimum(q0[tele], q1[tele]) - pull
        return np.clip(v, lo, hi)

    candidates: list[list[np.ndarray]] = []
    for base in (0.5 * (q0 + q1), q0, q1):
        for pull in (0.0, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0):
            candidates.append([pulled(base, pull)])
    for pull in (0.3, 0.5, 1.0, 2.0):  # pull in, swing, push out: around an obstacle between the ends
        candidates.append([pulled(q0, pull), pulled(q1, pull)])
    for k in range(1, len(q0)):  # one end's first joints with the other's last: turn, then swing
        for pull in (0.0, 0.3, 1.0):
            candidates.append([pulled(np.r_[q0[:k], q1[k:]], pull)])
            candidates.append([pulled(np.r_[q1[:k], q0[k:]], pull)])
    if safe is not None:
        candidates.append([np.asarray(safe, float)])
    # the same route twice (a pull clipped at the telescope's limit, ends that share joints) is
    # timed and checked once
    routes: list[list[np.ndarray]] = []
    for r in candidates:
        if not any(len(r) == len(o) and all(np.allclose(a, b, atol=1e-9) for a, b in zip(r, o, strict=True))
                   for o in routes):
            routes.append(r)
    moving = bool(np.any(state[1]) or np.any(state[2]))
    rest = (q0, zero, zero)
    options: list[list[Segment]] = []

    def clear(ms: list[Segment]) -> bool:
        return all(_move_clear(m, clearance, keep_off) for m in ms)

    if moving:
        try:
            brake = [ruckig_move(lim, state, rest, area_id, kind), ruckig_move(lim, rest, target, area_id, kind)]
            if clear(brake):
                options.append(brake)
        except SprayplanError:
            pass
    best = min((sum(m.duration for m in o) for o in options), default=math.inf)

    def consider(route: list[np.ndarray], best: float) -> float:
        vias = [(v, zero, zero) for v in route]
        try:
            rest_legs = [ruckig_move(lim, u, w, area_id, kind) for u, w in
                         zip(vias, [*vias[1:], target], strict=True)]
            if sum(m.duration for m in rest_legs) >= best or not clear(rest_legs):
                return best
            first = [ruckig_move(lim, state, vias[0], area_id, kind)]
            if not clear(first) and moving:
                first = [ruckig_move(lim, state, rest, area_id, kind), ruckig_move(lim, rest, vias[0], area_id, kind)]
        except SprayplanError:
            return best
        total = sum(m.duration for m in [*first, *rest_legs])
        if total < best and clear(first):
            options.append([*first, *rest_legs])
            return total
        return best

    for route in routes:
        best = consider([*route], best)
    # Rest poses drawn at random (seeded: the same plan every run), half anywhere within the
    # limits, half about the ends' midpoint: the wrist turned and the nozzle tilted away from an
    # obstacle beside the line, which no pose above combines with a swing (the dusty demo's
    # detours over the duct: 7.5-11.5 s through the section's middle, 3.4-4.1 s through such a
    # pose). Only the DETOUR_TRIES quickest by their rest-to-rest lower bound, and quicker than
    # the best so far, are timed.
    rng = np.random.default_rng(DETOUR_SEED)
    n = DETOUR_SAMPLES // 2
    drawn = np.r_[lo + rng.random((n, len(lo))) * (hi - lo),
                  0.5 * (q0 + q1) + rng.normal(0.0, 0.25, (n, len(lo))) * (hi - lo)]
    drawn = np.clip(drawn, lo, hi)
    bound = _rest_time(drawn - q0, lim) + _rest_time(q1 - drawn, lim)
    for i in np.argsort(bound)[:DETOUR_TRIES]:
        if bound[i] >= best:
            break
        best = consider([drawn[i]], best)
    return min(options, key=lambda o: sum(m.duration for m in o)) if options else None


def _rest_time(dq: np.ndarray, lim) -> np.ndarray:
    """(K,) the time-optimal jerk-limited rest-to-rest time of moves by ``dq`` (K, nq): the slowest joint's.

    Per joint the seven-phase profile: accelerate to the peak speed (the velocity limit, or
    what the distance allows) with the acceleration limit (or what the jerk allows), cruise,
    brake alike.
    """
    d = np.abs(np.atleast_2d(dq))
    v, a, j = lim.velocity, lim.acceleration, lim.jerk
    def ramp(vp):  # time to reach vp from rest
        return np.where(vp >= a * a / j, vp / a + a / j, 2.0 * np.sqrt(vp / j))
    t_v = ramp(v)
    d_v = v * t_v  # distance to reach v and brake from it
    # peak speed below v: d = vp ramp(vp); with the acceleration limit reached, else not
    vp_a = 0.5 * a * (-a / j + np.sqrt((a / j) ** 2 + 4.0 * d / a))
    vp_j = np.cbrt(0.25 * d * d * j)
    vp = np.where(vp_a >= a * a / j, vp_a, vp_j)
    t = np.where(d >= d_v, 2.0 * t_v + (d - d_v) / v, 2.0 * ramp(vp))
    return t.max(axis=1)


def _brake_room(seg: PassSegment, lim, clearance: Clearance, keep_off: float) -> tuple[PassSegment, float]:
    """``seg`` shortened at its end until the boom can brake from it clear of the surface.

    A run that ends at the keep-off distance ends at speed, and braking carries the boom on
    (a telescope extending at half a metre a second travels centimetres more). Returns the
    segment and the length given up [m] (none if no shortening of up to 0.8 m helps).
    """
    zero = np.zeros(len(lim.names))
    for d in (0.0, 0.05, 0.1, 0.2, 0.4, 0.8):
        if d > 0.5 * seg.length:
            break
        cut = seg.trimmed(0.0, d) if d else seg
        end = cut.end_state()
        try:
            brake = ruckig_move(lim, end, (end[0], zero, zero), seg.area_id, "brake")
        except SprayplanError:
            continue
        if _move_clear(brake, clearance, keep_off):
            return cut, d
    return seg, 0.0


def _settle(segments: list, pending: dict | None, state: tuple) -> tuple:
    """No turnaround follows the pending line after all: give it back its full end."""
    if pending is None:
        return state
    segments[-1] = pending["untrimmed"].trimmed(segments[-1].start - pending["untrimmed"].start, 0.0)
    return segments[-1].end_state()


def _spray_turnaround(lim, pending: dict, seg: PassSegment, area_id: int, clearance: Clearance,
                      keep_off: float, robot: Robot, params: SprayParams,
                      surface: Callable[[], tuple] | None = None) -> tuple[Segment, PassSegment] | None:
    """The spray-on turnaround from the pending line's (shortened) end into ``seg``.

    The turnaround lays Q t of material about the arch; the two lines it joins give up
    v t of their length at that end between them (the pending line already gave ``tail``),
    which keeps the layer's mass where it was. Returns (move, ``seg`` shortened at its start),
    or None when the move would not keep off the surface or would spray out of tolerance
    (``_turn_aims_well``, or where that proxy refuses, ``_turn_aims_on_surface`` on the areas'
    own surface, given by ``surface()`` as the verifier sees it).
    """
    prev_end = pending["untrimmed"].trimmed(0.0, pending["tail"]).end_state()
    head = pending["tail"]
    move = None
    for _ in range(2):  # the move's time depends a little on where the next line starts
        nxt = seg.trimmed(head, 0.0)
        try:
            move = ruckig_move(lim, prev_end, nxt.start_state(), area_id, "turnaround")
        except SprayplanError:
            return None
        head = max(seg.speed * move.duration - pending["tail"], 0.0)
    nxt = seg.trimmed(head, 0.0)
    move = ruckig_move(lim, prev_end, nxt.start_state(), area_id, "turnaround")
    if not _move_clear(move, clearance, keep_off):
        return None
    if not _turn_aims_well(move, robot, params):
        lean = max(pending["untrimmed"].lean_deg, seg.lean_deg)
        if surface is None or not _turn_aims_on_surface(move, robot, params, surface(), lean):
            return None
    move.spray_on = True
    return move, nxt


def _turn_aims_on_surface(move: Segment, robot: Robot, params: SprayParams, geo: tuple, lean_deg: float) -> bool:
    """Whether a turnaround keeps half the verifier's tolerances on the areas' own surface.

    ``geo``: (k-d tree, points, normals, spacing, footprint points), as the verifier's
    ``pose_geometry`` takes them. Every 0.05 s the jet must meet the surface or aim just past
    its edge (over the job's end arch), and where judged keep the standoff within 2.5 cm and the
    angle within half the allowed angle plus ``lean_deg``, the lean of the lines it joins (the
    verifier judges it against that lean). Where the lines lean up a wall's foot the two ends'
    plane that ``_turn_aims_well`` assumes is not the rock's (large_overbreak's first bay: 12 of
    the demo plan's turnarounds refused so, each a stop and a spray-off move instead; 7 now).
    """
    tree, P, Nrm, spacing, full = geo
    t = np.linspace(0.0, move.duration, max(int(np.ceil(move.duration / 0.05)), 8) + 1)
    q, _, _ = move.evaluate(t)
    Ts = np.array([robot.T_base_frame(qk) for qk in q])
    err, ang, status = pose_geometry(Ts[:, :3, 3], Ts[:, :3, 2], tree, P, Nrm, params.standoff,
                                     params.sigma_ref, spacing, full)
    if np.any(status == 2):
        return False
    j = status == 0
    return bool(np.all(err[j] <= 0.025) and np.all(ang[j] <= 0.5 * params.max_angle_deg + lean_deg))


_TOL_EVERY = 3  # samples between the tolerance checks of a pass's targets (6 cm at the default step)
_LEAN_WHOLE = 0.6  # share of a full footprint's points that makes a sample's footprint judged


def _tolerance_runs(runs: list, O_noz: np.ndarray, A: np.ndarray, geo: tuple, tilt: float,
                    params: SprayParams) -> list:
    """Runs of a pass cut where the jet would leave the verifier's tolerances on the area's surface.

    The footprint's plane, not the smoothed path, is what the jet meets: on rough rock (the
    real mine section's lower walls, whose footprints are blobs of rubble) and where the boom
    can only lean (a wall's foot beside the floor) the two part. A sample whose standoff would
    be 4.5 cm or more off on that plane, or whose angle would exceed the allowed angle (plus
    the lean, for one beyond it) less half a degree, is left out and reported unreachable like
    the rest of what no pose reaches. The check runs every ``_TOL_EVERY``-th sample (a
    footprint is 2 sigma_ref = 30 cm across); a sample between two checked ones is left out
    when either is.
    """
    tree, P, Nrm, spacing, full = geo
    n = len(O_noz)
    inside = np.zeros(n, bool)
    for s0, s1, _ in runs:
        inside[s0:s1] = True
    k = _TOL_EVERY
    at = np.unique(np.r_[np.arange(0, n, k), n - 1])
    at = at[inside[at] | inside[np.minimum(at + k, n - 1)] | inside[np.maximum(at - k, 0)]]
    err, ang, status = pose_geometry(O_noz[at], A[at], tree, P, Nrm, params.standoff, params.sigma_ref, spacing,
                                     full)
    # Where the area ends at the floor, a footprint is partly off its points: their plane tilts
    # by the foot normals' error, which a jet leaned 25-45 deg turns into centimetres of
    # standoff (on the demo 11 % of such samples read over 5 cm off on the perceived bay, 0.3 %
    # on the true rock, all with under 55 % of a full footprint). Only footprints with at
    # least 60 % on the area are judged (the mine section's feet: 9.4 % off the band with 60 %,
    # 10.6 % with 80 %, 9.2 % judging every footprint).
    aim = O_noz[at] + params.standoff * A[at]
    whole = tree.query_ball_point(aim, 2 * params.sigma_ref, return_length=True) >= _LEAN_WHOLE * full
    lean = math.degrees(tilt) if tilt > math.radians(params.max_angle_deg) + 1e-9 else 0.0
    bad_at = (status == 0) & whole & ((err > 0.045) | (ang > lean + params.max_angle_deg - 0.5))
    if not bad_at.any():
        return runs
    # each sample takes the verdicts of the checked samples on either side of it
    pos = np.searchsorted(at, np.arange(n))
    hi = np.clip(pos, 0, len(at) - 1)
    lo = np.clip(np.where(at[hi] == np.arange(n), hi, pos - 1), 0, len(at) - 1)
    bad = bad_at[lo] | bad_at[hi]
    return [(s0 + a, s0 + b, Q[a:b]) for s0, s1, Q in runs for a, b in _spans(~bad[s0:s1]) if b - a >= 5]


def _embed_side(sp, surf, ax: tuple[float, float]) -> tuple[tuple[bool, int], np.ndarray]:
    """An embed pass's side and end, and the profile position s of each of its samples.

    The side is that of the apex (s <= apex), the end the arch's (0 at the low x, 1 at the high).
    """
    _, near = cKDTree(surf.points).query(sp.surface)
    s_pass = surf.s_of_point[near]
    return ((bool(np.median(s_pass) <= surf.s_apex),
             int(np.median(sp.surface @ surf.axis) > 0.5 * (ax[0] + ax[1]))), s_pass)


def _widen_strips(sp: SprayPass, axis: np.ndarray, extra: list[float]) -> SprayPass:
    """A first-layer line shortened at its low-x / high-x end by ``extra`` [m] each (at most a third of it).

    An embed pass that the joint limits slow lays more per metre of arch than the strip the
    lines leave it (large_overbreak: embed passes at 0.21-0.26 m/s of 0.3, the strip beside
    them 110-116 mm): the lines leave that much more.
    """
    if not any(e > 0 for e in extra):
        return sp
    x = sp.surface @ axis
    lo, hi = float(x.min()), float(x.max())
    cap = (hi - lo) / 3
    keep = (x >= lo + min(extra[0], cap) - 1e-9) & (x <= hi - min(extra[1], cap) + 1e-9)
    if keep.sum() < 2:
        return sp
    return SprayPass(sp.area_id, sp.kind, sp.layer, sp.surface[keep], sp.normals[keep], sp.speed, sp.s,
                     sp.tilt_dir)


def _slowed_extra_at(stretches: list[tuple[float, float, float]], s: float, margin: float) -> float:
    """How much more a first-layer line at profile position ``s`` leaves its arch's strip [m].

    The most of the slowed embed stretches (s_lo, s_hi, extra) along that arch whose s range,
    widened by ``margin``, holds ``s``. Until the nineteenth session one slowed stretch widened
    the strip along the whole side: on the dusty scene's seed-6 rock three short stretches by the
    duct, at 0.16-0.20 m/s of 0.3, cut every first-layer line of the middle bay's duct-side wall by
    0.14 m at both ends, and that wall read 86 mm of 100.
    """
    return max((x for lo, hi, x in stretches if lo - margin <= s <= hi + margin), default=0.0)


def _embed_missed(s: float, missed: list[float] | None, spacing: float, s_range: tuple[float, float],
                  step: float) -> bool:
    """Whether most of a first-layer line's band lies where an embed pass missed.

    An embed pass that cannot reach a wall's foot leaves the strip beside its arch there to
    the first layer's lines, which then run full length (on the demo the feet beside the arches
    had been 30-50 % thin). The band is the line's share of the profile, ``spacing`` wide,
    inside the area; ``missed`` are the profile positions of the embed samples (``step`` apart)
    that no pose reached.
    """
    if not missed or not math.isfinite(s):
        return False
    lo, hi = max(s - 0.5 * spacing, s_range[0]), min(s + 0.5 * spacing, s_range[1])
    if hi - lo < step:  # a line past the foot: its band's part on the area
        lo, hi = (s_range[0], s_range[0] + step) if s < s_range[0] + step else (s_range[1] - step, s_range[1])
    m = np.asarray(missed)
    return bool(np.count_nonzero((m >= lo) & (m <= hi)) * step >= 0.5 * (hi - lo))


def _unobserved(area: SprayArea, surf, ax: tuple[float, float], params: SprayParams, area_m2: float,
                cell: float = 0.1) -> tuple[float, tuple]:
    """Area [m^2] of the bay whose surface no point measures, and its z range (``BayReport``)."""
    from planner.rescan import unobserved_cells

    P, _, none = unobserved_cells(area, surf, ax, params, cell)
    if not none.any():
        return 0.0, ()
    z = P[none, 2]
    return round(float(none.mean() * area_m2), 3), (round(float(z.min()), 2), round(float(z.max()), 2))


def _spans(ok: np.ndarray) -> list[tuple[int, int]]:
    """(start, end exclusive) of each run of True in ``ok``."""
    d = np.diff(np.r_[0, np.asarray(ok, dtype=np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _lean_tilts(params: SprayParams) -> list[float]:
    """Leans beyond ``max_angle_deg`` to try, smallest first [rad]: 15, 25, ... up to ``max_lean_deg``."""
    if params.max_lean_deg <= params.max_angle_deg:
        return []
    steps = [d for d in np.arange(15.0, params.max_lean_deg + 1e-9, 10.0) if d > params.max_angle_deg]
    if not steps or steps[-1] < params.max_lean_deg - 1e-9:
        steps.append(params.max_lean_deg)
    return [math.radians(float(d)) for d in steps]


def _leaned_intervals(segments: Sequence[Segment]) -> tuple[tuple[float, float, float], ...]:
    """(start, end, lean [deg]) of the spray-on stretches planned beyond the allowed angle."""
    out: list[list[float]] = []
    t = 0.0
    for s in segments:
        if s.spray_on and s.lean_deg > 0:
            if out and abs(out[-1][1] - t) < 1e-9:
                out[-1][1] = t + s.duration
                out[-1][2] = max(out[-1][2], s.lean_deg)
            else:
                out.append([t, t + s.duration, s.lean_deg])
        t += s.duration
    return tuple((round(a, 4), round(b, 4), round(c, 2)) for a, b, c in out)


def _turn_aims_well(move: Segment, robot: Robot, params: SprayParams, n: int = 9) -> bool:
    """Whether the nozzle keeps its standoff and angle through a turnaround.

    The surface under a turnaround is taken as the plane the two ends aim at, swept from one
    to the other; half the verifier's tolerances must hold, so that rock it meets there
    still passes.
    """
    t = np.linspace(0.0, move.duration, n)
    q, _, _ = move.evaluate(t)
    Ts = np.array([robot.T_base_frame(qk) for qk in q])
    o, a = Ts[:, :3, 3], Ts[:, :3, 2]
    tau = (t / max(move.duration, 1e-9))[:, None]
    aim = (1 - tau) * (o[0] + params.standoff * a[0]) + tau * (o[-1] + params.standoff * a[-1])
    ax = (1 - tau) * a[0] + tau * a[-1]
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    cosang = np.clip(np.sum(a * ax, axis=1), -1, 1)
    height = np.sum((aim - o) * ax, axis=1)
    ok_angle = np.degrees(np.arccos(cosang)).max() <= 0.5 * params.max_angle_deg
    ok_standoff = np.abs(height / np.maximum(cosang, 1e-6) - params.standoff).max() <= 0.025
    return bool(ok_angle and ok_standoff)


def _safe_pose(ik: NozzleIK, surf: ProfileSurface, ax: tuple[float, float]) -> np.ndarray | None:
    """A rest pose inside the section, or None when the boom cannot get there.

    The nozzle sits on the profile's centre before the bay, spraying along the axis (or, in a
    narrow section, down or up); the first of these the boom reaches is taken.
    """
    uv = surf.profile_uv.mean(axis=0)
    for back in (1.0, 2.0, 0.5, 0.0):
        centre = uv[0] * surf.u + uv[1] * surf.w + (ax[0] - back) * surf.axis
        for a in (surf.axis, -surf.w, surf.w):
            try:
                return ik.solve(centre, a, restarts=8, pick="margin").q
            except Unreachable:
                continue
    return None


_SUGGEST_CLEAR_SHARE = 0.75


def _suggest_rig_shift(ik: NozzleIK, points: np.ndarray, normals: np.ndarray, axis: np.ndarray,
                       params: SprayParams, clearance: Clearance | None = None) -> tuple[str, float | None]:
    """The smallest rig move along ``axis`` from which sample points of a skipped part reach, in words and [m].

    Reached means a pose within the allowed angle for every sample point, whose nozzle and boom
    keep ``params.keep_off`` from the surface cloud of ``clearance`` (when given, as the moved
    rig stands) for at least ``_SUGGEST_CLEAR_SHARE`` of them: the first pose found is not
    chosen for clearance, and the plan leans at a foot where it is not (large_overbreak's first
    bay from 1.0 m back: 11 of 12 clear, the foot beside the floor 0.15 m). Behind the dusty
    scene's ventilation duct 2-3 of 12 are, from any move: reached from nowhere, reported so.
    """
    from kinematics.reachability import reachability

    idx = np.linspace(0, len(points) - 1, min(12, len(points))).astype(int)
    P, N = points[idx], normals[idx]
    for shift in sorted(np.arange(-4.0, 4.01, 0.5), key=abs):
        if shift == 0:
            continue
        res = reachability(ik, P - shift * axis, N, params.standoff,
                           math.radians(params.max_angle_deg), restarts=2)
        if res.reachable.all() and (clearance is None or np.mean(
                clearance.of(res.q, offset=shift * axis)[0] >= params.keep_off) >= _SUGGEST_CLEAR_SHARE):
            return f"move the rig {shift:+.1f} m along its x axis to reach the skipped parts", float(shift)
    return "no rig position within 4 m along the tunnel reaches the skipped parts", None


def plan_areas(areas: Sequence[SprayArea], robot: Robot, params: SprayParams | None = None,
               home: np.ndarray | None = None, max_jump: float = 0.05,
               on_progress: Callable[[int, int], None] | None = None,
               keep_off_points: np.ndarray | None = None,
               raster: Callable[..., list[SprayPass]] = raster_passes) -> PlanResult:
    """Plan all ``areas`` (in the robot's base frame) into one trajectory from and back to ``home``.

    Args:
        areas: bays to spray, in order.
        robot: the robot; its tool frame's z axis is the spray axis.
        params: spray parameters (defaults of the default scene).
        home: rest configuration at start and end (default: the configuration of the first
            spray sample, so that the job starts and ends at the first pass).
        max_jump: largest joint step between neighbouring IK samples [rad or m].
        on_progress: called with (passes done, passes total) while planning.

    """
    params = params or SprayParams()
    if not areas:
        raise BadInput("areas", "no spray areas to plan")
    for a in areas:
        if a.frame != robot.base:
            raise BadInput(f"spray area {a.id}", f"must be in the robot's base frame "
                           f"{robot.base!r}, got {a.frame!r}")
    lim = robot.limits
    # 1.5 % of each range stays free at both ends: room to brake and turn within the limits.
    ik = NozzleIK(robot, position_tol=1e-6, axis_tol=1e-6, limit_margin=0.015)
    mount = robot.T_base_frame(robot.neutral(), robot.frames[1] if len(robot.frames) > 1
                               else robot.base)[:3, 3]
    if "boom_mount" in robot.frames:
        mount = robot.T_base_frame(robot.neutral(), "boom_mount")[:3, 3]

    plans = []
    line_ends: dict = {}
    fitted = [(a, fit_surface(a.points, a.normals, a.arch_planes)) for a in areas]
    # Arch planes are the arches' centre planes (perception measures them, the simulator's bays
    # run between them); the bay's rock begins half a flange (``overrun``) inside each.
    spans = []
    for a, surf in fitted:
        c0, c1 = _arch_coordinates(a, surf)
        if c1 - c0 <= 2 * params.overrun + 2 * params.sample_step:
            raise BadInput(f"spray area {a.id}", f"its arch planes are {c1 - c0:.3f} m apart: no bay between "
                           f"two arch flanges of {2 * params.overrun:.3f} m")
        spans.append((c0 + params.overrun, c1 - params.overrun))
    for (area, surf), ax in zip(fitted, spans, strict=True):
        # Where a neighbouring bay of this job shares an arch (its plane within a flange and a
        # half), both bays' lines end at the middle between the two planes.
        # Arches that end the job: the lines reach seam_overlap past the arch's middle onto the
        # neighbouring lining, so that the lining is full up to the arch.
        lo, hi = ax[0] - params.overrun - params.seam_overlap, ax[1] + params.overrun + params.seam_overlap
        share = 2 * params.overrun + 0.1
        seams = [True, True]
        for o in spans:
            if o is ax:
                continue
            if abs(o[1] - ax[0]) < share:
                lo, seams[0] = 0.5 * (o[1] + ax[0]), False
            if abs(o[0] - ax[1]) < share:
                hi, seams[1] = 0.5 * (o[0] + ax[1]), False
        passes = (raster(area.id, surf, ax, params, (lo, hi), tuple(seams)) if raster is raster_passes
                  else raster(area.id, surf, ax, params))

        # The bay's lining runs over half of each bounding arch (its lines cover that far),
        # so that neighbouring bays tile the lining.
        # (not the seam overlap past an arch that ends the job: that lining is the neighbour's).
        area_m2 = surf.profile_length * (min(hi, ax[1] + params.overrun) - max(lo, ax[0] - params.overrun))
        plans.append((area, surf, ax, passes, area_m2))
        line_ends[area.id] = (lo, hi)
    total_passes = sum(sum(1 for q in p[3] if q.kind != 'fallback') for p in plans)

    all_points = (np.concatenate([a.points for a in areas]) if keep_off_points is None
                  else np.asarray(keep_off_points, float))
    clearance = Clearance(robot, all_points, cap=params.keep_off + 0.1)  # only near misses matter here
    segments: list[Segment] = []
    reports = []
    if home is not None:
        home = np.clip(robot.clamp(home), ik.lower, ik.upper)
    zero = np.zeros(robot.nq)
    state = (home, zero, zero) if home is not None else None
    q_prev: np.ndarray | None = home
    done = 0
    # Lean at most 90 % of the allowed angle: the verifier measures against its own smoothed normal.
    m_a = math.radians(params.max_angle_deg)
    tilts = [0.0, 0.45 * m_a, 0.9 * m_a]
    leans = _lean_tilts(params)  # beyond the allowed angle, up (or down) the wall, where nothing else reaches
    surface_cache: list = []

    def verifier_surface() -> tuple:
        """The areas' own surface as the verifier sees it (built when a lean is first tried)."""
        if not surface_cache:
            pts = np.concatenate([a.points for a in areas])
            tree = cKDTree(pts)
            surface_cache.append((tree, pts, np.concatenate([a.normals for a in areas]),
                                  *surface_stats(tree, pts, params.sigma_ref)))
        return surface_cache[0]
    pending = None       # the last line, its end shortened for a turnaround that may follow
    last_turn = 1.0      # duration of the last spray-on turnaround [s] (a first guess)
    line_pitch = params.spacing
    for area, surf, _ax, passes, area_m2 in plans:
        speeds: dict[int, float] = {}
        unreachable = []
        leaned: list[dict] = []
        detours: list[float] = []  # the time of each move that went round the keep-off cloud
        limit_skips: list[str] = []
        slowed = []
        max_tilt = 0.0
        n_pass = 0
        first_seg = len(segments)
        safe = _safe_pose(ik, surf, _ax)
        skipped_pts, skipped_nrm = [], []
        # per (side of the apex: s <= apex, arch end: 0 at the low x, 1 at the high), the embed
        # passes that failed, and the profile positions the others missed
        failed_sides: set[tuple[bool, int]] = set()
        lost_s: dict[tuple[bool, int], list[float]] = {}
        # per such side and end, how much wider [m] the strip an embed pass slowed by the joint
        # limits lays (it runs slower, so it lays more per metre of arch than the lines leave it),
        # and over which profile positions s: (s_lo, s_hi, extra) per slowed stretch
        slowed_extra: dict[tuple[bool, int], list[tuple[float, float, float]]] = {}
        use = [p for p in passes if p.kind != "fallback"]
        fallback: dict | None = None  # full-length first-layer lines, made when an embed pass fails
        queue = list(use)
        pieces: list[SprayPass] = []  # stretches of seam passes, planned on their own
        while queue:
            sp = queue.pop(0)
            ends: list[int] = []  # the arch ends where this first-layer line takes over the embed strip
            if sp.kind == "line" and sp.layer == 0:
                side = sp.s <= surf.s_apex
                ends = [e for e in (0, 1) if (side, e) in failed_sides
                        or _embed_missed(sp.s, lost_s.get((side, e)), line_pitch, surf.s_range, params.sample_step)]
            if ends and raster is raster_passes and fallback is None:
                fallback = {round(p.s, 6): p for p in raster(area.id, surf, _ax, params.replace(embed_arches=False),
                                                             line_ends[area.id]) if p.kind == "line" and p.layer == 0}
            if ends and fallback and round(sp.s, 6) in fallback:
                # the embed pass at that arch failed (or missed this line's part of the profile,
                # as at a foot it cannot reach): the line runs on to that arch, and keeps leaving
                # the strip at the other to its embed pass (measured: running both ends on made
                # the inclined demo's shared arch 112-115 mm thick, with one pass lost at the other)
                f = fallback[round(sp.s, 6)]
                xf, xs = f.surface @ surf.axis, sp.surface @ surf.axis
                keep = np.ones(len(xf), bool)
                if 0 not in ends:
                    keep &= xf >= xs.min() - 1e-9
                if 1 not in ends:
                    keep &= xf <= xs.max() + 1e-9
                P_f, N_f = f.surface[keep], f.normals[keep]
                forward = np.dot(sp.surface[-1] - sp.surface[0], P_f[-1] - P_f[0]) > 0
                sp = SprayPass(f.area_id, "line", 0, P_f if forward else P_f[::-1].copy(),
                               N_f if forward else N_f[::-1].copy(), f.speed, f.s)
            if sp.kind == "line" and sp.layer == 0:
                sp = _widen_strips(sp, surf.axis, [0.0 if e in ends else _slowed_extra_at(
                    slowed_extra.get((sp.s <= surf.s_apex, e), []), sp.s, 0.5 * line_pitch) for e in (0, 1)])
            side_of = None  # an embed pass's _embed_side, found when first needed
            best = None
            allowed = None  # the most a tilt within the allowed angle reaches, and its runs
            piece = any(q is sp for q in pieces)
            base_tilts = [(_EMBED_LEAN * m_a, 1.0)] if sp.kind == "embed" else \
                [(t, 1.0) for t in tilts + leans] + [(t, -1.0) for t in leans]
            for tilt, up in base_tilts:
                if up < 0 and best is not None and best[0] >= 0.9 * len(best[2]):
                    break
                # a lean beyond the allowed angle goes up the wall: the nozzle rises off the floor;
                # where that leaves most of a line unreached, down it (behind an obstacle on the
                # crown's side, the dusty scene's duct: seen from above it)
                toward = mount if tilt <= m_a else sp.surface + np.array([0.0, 0.0, up])
                O_noz, A = _nozzle_targets(sp, params.standoff, tilt, toward)
                runs = _keep_off_runs(_solve_pass(ik, O_noz, A, q_prev, max_jump), clearance, params.keep_off)
                if runs and tilt >= tilts[-1]:
                    # The last lean within the allowed angle (9 deg) and every one beyond it are
                    # cut where the jet would break the verifier's tolerances (RoBetArme panel:
                    # 36 of 403 samples read 10-11 deg uncut). Cutting every pass so was tried:
                    # the real mine section 1.5 / 1.1 % off the band / over 10 deg against
                    # 4.3 / 2.9 %, but 1.05 m^2 of its 12.8 left unsprayed (0.68), and the
                    # large_overbreak demo's bays 1-3 fell from 89.4 / 95.4 / 81.3 % within
                    # +-10 % to 86.0 / 90.1 / 73.8 %: rough rock is what shotcrete is for.
                    runs = _tolerance_runs(runs, O_noz, A, verifier_surface(), tilt, params)
                covered = sum(r[1] - r[0] for r in runs)
                if best is None or covered > best[0]:
                    best = (covered, tilt, O_noz, runs, up)
                if tilt <= m_a and (allowed is None or covered > allowed[0]):
                    allowed = (covered, runs)
                if covered == len(O_noz):
                    break
            covered, tilt, O_noz, runs, up = best
            split = allowed if allowed is not None and allowed[0] > 0 else (covered, runs)
            if sp.kind == "line" and not math.isfinite(sp.s) and not piece and 0 < split[0] < len(O_noz):
                # A seam pass runs along the profile, a whole wall at one tilt. Where no tilt
                # within the allowed angle reaches all of it (a foot near the rig), one lean
                # for the whole wall sprayed 8 m of wall 15 deg off its normal for a foot's
                # sake, and on large_overbreak's first bay left a foot and 1 m of the other wall
                # unreached even so. The pass is planned again stretch by stretch instead (what
                # the allowed angle reaches, and what it does not), each with the least tilt or
                # lean that reaches it, foot first. Each stretch costs a move (2-3 s): embed
                # passes are not split so, because the lines take over the strip where an embed
                # pass misses (split, the dusty demo's plan efficiency fell 0.902 -> 0.890), and
                # nothing else lays a seam pass's strip.
                ok = np.zeros(len(O_noz), bool)
                for r0, r1, _ in split[1]:
                    ok[r0:r1] = True
                cuts = np.flatnonzero(np.diff(ok.astype(np.int8))) + 1
                bounds = [0, *cuts.tolist(), len(ok)]
                new = [sp.piece(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b - a >= 2]
                pieces.extend(new)
                queue[:0] = new
                total_passes += len(new) - 1
                continue
            lean_deg = round(math.degrees(tilt), 3) if tilt > m_a + 1e-9 else 0.0
            mask = np.zeros(len(O_noz), bool)
            if sp.kind == "line" and sp.layer not in speeds:
                speeds[sp.layer] = float(np.clip(sp.speed, params.min_speed, params.max_speed))
            for s0, s1, Q in runs:
                mask[s0:s1] = True
                whole_head, whole_tail = s0 == 0, s1 == len(O_noz)
                speed = speeds[sp.layer] if sp.kind == "line" else sp.speed
                # A leaned line keeps the layer's speed: its footprint stretches by 1 / cos(lean)
                # up and down the profile, but the material per metre of line is the same, and the
                # comb of lines spreads it to the same mean thickness. (Running it slower by cos
                # had made up for feet beside the arches that the embed passes missed; those now
                # take full-length lines. Demo: within +-10 % 91.7 / 98.1 / 91.1 % slower by cos,
                # 91.8 / 98.1 / 90.8 % at speed, plan efficiency 0.889 -> 0.893 per end bay.)
                seg = pass_segment(sp.surface[s0:s1], Q, speed, lim, area.id, sp.kind, sp.layer)
                seg.lean_deg = lean_deg
                if not whole_tail:  # the run stops at the keep-off distance, at speed: room to brake
                    seg, given_up = _brake_room(seg, lim, clearance, params.keep_off)
                    if given_up:
                        lost_n = min(int(round(given_up / params.sample_step)), s1 - s0 - 1)
                        mask[s1 - lost_n:s1] = False
                        s1 -= lost_n
                if seg.speed < 0.5 * speed:
                    # at under half its speed the pass would lay twice its layer: skip it and say so
                    mask[s0:s1] = False
                    limit_skips.append(f"a {sp.kind} pass would need {seg.speed:.3f} m/s of {speed:.3f} "
                                       "(joint limits); skipped rather than over-sprayed")
                    continue
                if seg.speed < speed - 1e-9:
                    slowed.append({"kind": sp.kind, "requested": speed, "speed": round(seg.speed, 4)})
                    if sp.kind == "embed":
                        side_of = side_of or _embed_side(sp, surf, _ax)
                        extra = (1 - params.rebound) * params.flow_rate_m3_s * (1 / seg.speed - 1 / speed) \
                            / params.layer_thickness
                        s_run = side_of[1][s0:s1]
                        slowed_extra.setdefault(side_of[0], []).append(
                            (float(s_run.min()), float(s_run.max()), extra))
                first_move = not segments
                if state is None:  # start at rest at the first spray sample
                    home = seg.start_state()[0]
                    state = (home, zero, zero)
                kind = "approach" if first_move else "between passes"
                aid = -1 if first_move else area.id
                if not can_stop(lim, seg.end_state()):  # it would leave the boom no move, not even a stop
                    mask[s0:s1] = False
                    limit_skips.append("the boom could not stop within the joint limits after this pass")
                    continue
                turn = None
                if (params.spray_turnarounds and sp.kind == "line" and whole_head and pending is not None
                        and pending["key"] == (area.id, sp.layer) and abs(pending["s"] - sp.s) < 1.5 * line_pitch):
                    turn = _spray_turnaround(lim, pending, seg, area.id, clearance, params.keep_off, robot, params,
                                             verifier_surface)
                if turn is not None:
                    moves, seg = [turn[0]], turn[1]
                    moves[0].lean_deg = max(pending["untrimmed"].lean_deg, seg.lean_deg)
                else:
                    state = _settle(segments, pending, state)
                pending = None
                try:
                    if turn is None:
                        try:
                            moves = [ruckig_move(lim, state, seg.start_state(), aid, kind)]
                        except SprayplanError:  # the direct move would cross a joint limit
                            moves = []
                        if not moves or not _move_clear(moves[0], clearance, params.keep_off):
                            around = _detour(lim, robot.prismatic, state, seg.start_state(), safe, clearance,
                                             params.keep_off, aid, kind)
                            if around:
                                moves = around
                                detours.append(sum(m.duration for m in around))
                        if not moves:
                            raise SprayplanError("no move to this pass stays within the joint limits")
                    if not all(_move_clear(m, clearance, params.keep_off) for m in moves):
                        raise SprayplanError("no move to this pass keeps the boom off the surface")
                except SprayplanError as e:  # the move would cross a limit or the surface: skip the run
                    mask[s0:s1] = False
                    limit_skips.append(str(e))
                    continue
                if params.spray_turnarounds and sp.kind == "line" and whole_tail:
                    # spray on into the turnaround that may follow: shorten this line's end by
                    # half of what the last turnaround laid, the next line's start by the rest
                    tail = 0.5 * seg.speed * last_turn
                    segments += [*moves, seg.trimmed(0.0, tail)]
                    pending = {"key": (area.id, sp.layer), "s": sp.s, "untrimmed": seg, "tail": tail}
                else:
                    segments += [*moves, seg]
                state = segments[-1].end_state()
                if turn is not None:
                    last_turn = turn[0].duration
                q_prev = state[0]
                n_pass += 1
                if sp.kind != "embed":
                    max_tilt = max(max_tilt, tilt)
            if lean_deg and mask.any():
                pts = sp.surface[mask]
                xm = pts @ surf.axis
                leaned.append({"kind": sp.kind, "angle_deg": round(lean_deg, 1), "toward": "up" if up > 0 else "down",
                               "area_m2": round(float(np.count_nonzero((xm >= _ax[0] - params.overrun)
                                                                       & (xm <= _ax[1] + params.overrun)))
                                                * params.sample_step * params.spacing, 4),
                               "x_range": [round(float(xm.min()), 3), round(float(xm.max()), 3)],
                               "z_range": [round(float(pts[:, 2].min()), 3), round(float(pts[:, 2].max()), 3)]})
            if sp.kind == "embed" and not mask.all():
                key, s_pass = side_of or _embed_side(sp, surf, _ax)
                if not mask.any():  # the whole embed pass is lost
                    failed_sides.add(key)
                else:
                    # the lines take over its strip only where it missed: where it sprayed, a
                    # full-length line would lay the strip twice (dusty demo: an embed pass 40 %
                    # cut by the duct, beside it 43 % of the wall over +10 %)
                    lost_s.setdefault(key, []).extend(s_pass[~mask].tolist())
            if not mask.all():
                miss = ~mask
                pts = sp.surface[miss]
                # lost length along the bay (not over the seams) times the band the pass lays
                xm = pts @ surf.axis
                length = float(np.count_nonzero((xm >= _ax[0] - params.overrun) & (xm <= _ax[1] + params.overrun))
                               ) * params.sample_step
                width = params.sigma_ref
                if sp.kind == "line" and not math.isfinite(sp.s):  # a line of some other raster
                    width = params.spacing
                elif sp.kind == "line":  # its band of the profile, inside the area (not past a foot)
                    lo_s, hi_s = max(sp.s - params.spacing / 2, surf.s_range[0]), min(sp.s + params.spacing / 2,
                                                                                     surf.s_range[1])
                    width = max(hi_s - lo_s, 0.0)
                unreachable.append({
                    "kind": sp.kind,
                    "area_m2": round(length * width, 4),
                    "x_range": [round(float(v), 3) for v in (pts @ surf.axis).min(keepdims=True).tolist()
                                + (pts @ surf.axis).max(keepdims=True).tolist()],
                    "s_range": [round(float(sp.s), 3)] * 2 if sp.kind == "line" else [],
                    "z_range": [round(float(pts[:, 2].min()), 3), round(float(pts[:, 2].max()), 3)],
                })
                skipped_pts.append(pts)
                skipped_nrm.append(sp.normals[miss])
            done += 1
            if on_progress:
                on_progress(done, total_passes)
        state = _settle(segments, pending, state)
        pending = None
        bay_segments = segments[first_seg:]
        t_bay = sum(s.duration for s in bay_segments)
        t_spray = sum(s.duration for s in bay_segments if s.spray_on)
        # The lower bound counts what is sprayed: the bay less its unreachable parts.
        # Each layer's lines tile the bay once, so a layer's lost lines lose their share of it;
        # embed passes are extra and lose no area.
        lost = min(sum(u["area_m2"] for u in unreachable if u["kind"] == "line") / params.layers, area_m2)
        lb = params.lower_bound_s(area_m2 - lost)
        suggestion, shift = "", None
        if skipped_pts and lost > 0.005:  # (an embed pass's miss that lines spray instead loses nothing)
            suggestion, shift = _suggest_rig_shift(ik, np.concatenate(skipped_pts),
                                                   np.concatenate(skipped_nrm), surf.axis, params, clearance)
        unseen_m2, unseen_z = _unobserved(area, surf, _ax, params, area_m2)
        reports.append(BayReport(area.id, round(area_m2, 4), round(lb, 3), round(t_bay, 3),
                                 round(t_spray, 3), round(lb / t_bay, 4) if t_bay > 0 else 0.0,
                                 n_pass, tuple(unreachable), round(lost, 4), round(math.degrees(max_tilt), 2),
                                 tuple(slowed), tuple(dict.fromkeys(limit_skips)), suggestion, tuple(leaned),
                                 unseen_m2, unseen_z, shift, detours=len(detours),
                                 detour_s=round(sum(detours), 3),
                                 profile_length_m=round(float(surf.s_range[1] - surf.s_range[0]), 3)))
    if not any(isinstance(s, PassSegment) for s in segments):
        raise SprayplanError("nothing of the spray areas is reachable: " +
                             "; ".join(r.suggestion for r in reports if r.suggestion))
    try:
        segments.append(ruckig_move(lim, state, (home, zero, zero), -1, "retreat"))
    except SprayplanError:
        # the way home would cross a joint limit: come to rest where the last pass ended
        segments.append(ruckig_move(lim, state, (np.clip(state[0], ik.lower, ik.upper), zero, zero), -1, "stop"))
    t, q, qd, qdd, spray, seg_of = sample_segments(segments, params.dt)
    leaned_iv = _leaned_intervals(segments)
    if params.skip_out_of_tolerance:
        spray, reports = _skip_out_of_tolerance(robot, q, spray, seg_of, segments, leaned_iv, params,
                                                verifier_surface(), reports)
    traj = JointTrajectory(robot.joint_names, params.dt, t, q, qd, qdd, spray,
                           {"flow_rate_m3_s": params.flow_rate_m3_s, "rebound": params.rebound,
                            "sigma_ref": params.sigma_ref, "standoff": params.standoff,
                            "target_thickness": params.target_thickness},
                           lim.as_dict(), leaned_iv)
    return PlanResult(traj, tuple(reports), tuple(segments))


_SKIP_MIN_ON = 0.2  # [s] a spray-on stretch between two skipped ones shorter than this is skipped too
_SKIP_CHUNK = 4000  # samples judged at once (bounded memory on long jobs)


def _skip_out_of_tolerance(robot: Robot, q: np.ndarray, spray: np.ndarray, seg_of: np.ndarray, segments: list,
                           leaned_iv: tuple, params: SprayParams, geo: tuple, reports: list
                           ) -> tuple[np.ndarray, list]:
    """Spray off wherever the verifier would judge the jet out of its tolerances (``skip_out_of_tolerance``).

    Every spray-on sample is judged as ``planner.verify`` judges it, on the same surface (the
    areas' own points and normals): standoff within 5 cm (less 1 mm of slack) on the
    footprint's plane, angle within ``max_angle_deg`` plus the planned lean (less 0.05 deg).
    A spray-on stretch shorter than ``_SKIP_MIN_ON`` left between two skipped ones is skipped
    too (a valve does not open for a few samples). Each bay's report gains the skipped
    stretches, and its unreachable area, lower bound, spray time and efficiency count them.
    """
    from dataclasses import replace

    tree, P, Nrm, spacing, full = geo
    idx = np.flatnonzero(spray)
    if not len(idx):
        return spray, reports
    dt = params.dt
    n = len(idx)
    bad = np.zeros(n, bool)
    hits = np.zeros((n, 3))
    # Every sample, as the verifier judges it (judging every 3rd, then only those beside the
    # near ones, missed some on the real mine section's rubble: the verifier's hit point and
    # footprint jump between neighbours).
    for c0 in range(0, n, _SKIP_CHUNK):
        k = idx[c0:c0 + _SKIP_CHUNK]
        T = np.array([robot.T_base_frame(q[i]) for i in k])
        o, a = T[:, :3, 3], T[:, :3, 2]
        err, ang, status = pose_geometry(o, a, tree, P, Nrm, params.standoff, params.sigma_ref, spacing, full)
        lim_deg = params.max_angle_deg + planned_lean(leaned_iv, dt, k)
        err, ang = np.nan_to_num(err), np.nan_to_num(ang)
        bad[c0:c0 + len(k)] = (status == 0) & ((err > 0.05 - 1e-3) | (ang > lim_deg - 0.05))
        hits[c0:c0 + len(k)] = o + params.standoff * a
    if not bad.any():
        return spray, reports
    out = spray.copy()
    out[idx[bad]] = False
    # short spray-on stretches between skipped ones go too
    on = np.flatnonzero(out)
    if len(on):
        brk = np.flatnonzero(np.diff(on) > 1)
        starts, ends = np.r_[on[0], on[brk + 1]], np.r_[on[brk], on[-1]] + 1
        min_n = int(round(_SKIP_MIN_ON / dt))
        for a0, a1 in zip(starts, ends, strict=True):
            if a1 - a0 < min_n and (a0 > 0 and spray[a0 - 1]) and (a1 < len(spray) and spray[a1]):
                out[a0:a1] = False
    skipped = spray & ~out
    sk = skipped[idx]
    # per bay and kind of segment: the skipped stretches, their length along the surface
    step = np.r_[0.0, np.linalg.norm(np.diff(hits, axis=0), axis=1)]
    step[1:][np.diff(idx) > 1] = 0.0  # no length across a gap in the spray-on samples
    step = np.minimum(step, params.max_speed * dt * 1.5)
    by_bay: dict[int, list[dict]] = {}
    kinds = np.array([getattr(segments[seg_of[i]], "kind", "pass") for i in idx])
    aids = np.array([segments[seg_of[i]].area_id for i in idx])
    for aid in np.unique(aids[sk]):
        for kind in np.unique(kinds[sk & (aids == aid)]):
            m = sk & (aids == aid) & (kinds == kind)
            length = float(step[m].sum())
            width = params.sigma_ref if kind == "embed" else params.spacing
            by_bay.setdefault(int(aid), []).append({
                "kind": str(kind), "samples": int(m.sum()), "area_m2": round(length * width, 4),
                "x_range": [round(float(hits[m, 0].min()), 3), round(float(hits[m, 0].max()), 3)],
                "z_range": [round(float(hits[m, 2].min()), 3), round(float(hits[m, 2].max()), 3)]})
    new = []
    for r in reports:
        parts = by_bay.get(r.area_id)
        if not parts:
            new.append(r)
            continue
        # lines and turnarounds tile the bay once per layer; embed passes are extra (as for unreachable)
        lost = sum(p["area_m2"] for p in parts if p["kind"] != "embed") / params.layers
        lost_all = min(r.unreachable_m2 + lost, r.area_m2)
        lb = params.lower_bound_s(r.area_m2 - lost_all)
        off_s = sum(p["samples"] for p in parts) * dt
        new.append(replace(r, out_of_tolerance=tuple(parts), unreachable_m2=round(lost_all, 4),
                           spray_time_s=round(max(r.spray_time_s - off_s, 0.0), 3), lower_bound_s=round(lb, 3),
                           efficiency=round(lb / r.time_s, 4) if r.time_s > 0 else 0.0))
    return out, new
