"""Seam touch-up: the strip along an arch that ends the job, predicted by the deposition model.

A bay's lining runs over half of each bounding arch. Where an arch is shared, both bays'
lines meet over it; where it ends the job, nothing lays past it, and the edge of the comb of
Gaussian passes leaves the strip under the flange's outer half thin: on the default demo the
arch's middle line holds 66-68 mm of 100, the whole lack between the end bays' 90 % and 95 %
within +-10 %. No scan measures that strip (the LiDAR sees the flange before and after), so
the closed loop takes it from the deposition model: the trajectory's nozzle poses on the
bay's own surface, its profile continued to the arch's middle. A pass along the arch,
``offset`` outside its middle, at the speed that lays what the strip lacks, fills it; both
are chosen on that prediction (``seam_passes``), and a pass that would not make the strip
more even is not planned. The prediction is then made again from the trajectory planned for
the passes (``plan_seam_passes``): where the boom cannot hold a pass's speed, the pass lays more
than the pass was chosen for, and a pass that no longer evens its strip is dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from perception.area import SprayArea
from planner.coverage import deposit
from planner.params import SprayParams
from planner.raster import SprayPass, _smooth
from planner.surface import ProfileSurface, fit_surface

__all__ = ["SeamPass", "job_end_arches", "plan_seam_passes", "seam_passes", "seam_raster"]

_OFFSETS = (0.0, 0.5, 1.0, 1.5)  # pass offsets outside the arch's middle tried, in sigma_ref
# The lowest stretch of each wall, in sigma_ref along the profile, that may take its own speed:
# the job's embed passes miss the feet near the rig, and the corner between the end arch and
# the floor lacks more than the rest of the strip (dusty demo: 47-53 mm at the arch's middle
# below z 0.4 m, 65-74 mm above it).
_FOOT = 4.0


@dataclass(frozen=True)
class SeamPass:
    """A touch-up pass along an arch that ends the job.

    Attributes:
        area_id: the bay whose outer arch it runs along.
        x: where it runs, along the bay's surface axis [m] (``offset`` outside the arch's middle).
        arch_x: the arch's middle along that axis [m]; outward: +1 if the job lies at lower x.
        speed: nozzle speed [m/s]; within_before, within_after: predicted share of the strip
            (the arch's middle to ``depth`` inside it) within +-10 % of the target.
        lack_mm: the strip's median lack at the arch's middle before the pass [mm].
        foot_speeds: speeds over the lowest ``_FOOT`` sigma_ref of the profile at its low-s
            and its high-s foot [m/s] (``speed`` where the foot needs no speed of its own).
        foot: that stretch's length along the profile [m].
        within_planned: the strip's share within +-10 % predicted from the trajectory planned
            for the passes (None until planned).
        dropped: why the pass was left out of the touch-up (None when it is in it).
    """

    area_id: int
    x: float
    arch_x: float
    outward: float
    speed: float
    within_before: float
    within_after: float
    lack_mm: float
    foot_speeds: tuple[float, float] | None = None
    foot: float = 0.0
    within_planned: float | None = None
    dropped: str | None = None

    def as_dict(self) -> dict:
        """JSON-ready summary (metrics.json's ``closed_loop.seam_passes``)."""
        feet = self.foot_speeds or (self.speed, self.speed)
        return {"area": self.area_id, "arch_x": round(self.arch_x, 3), "pass_x": round(self.x, 3),
                "speed_m_s": round(self.speed, 4), "foot_speeds_m_s": [round(v, 4) for v in feet],
                "foot_m": round(self.foot, 3), "lack_mm": round(self.lack_mm, 1),
                "predicted_within_10pct": [round(self.within_before, 4), round(self.within_after, 4)],
                "planned_within_10pct": None if self.within_planned is None else round(self.within_planned, 4),
                "dropped": self.dropped}


def job_end_arches(areas: Sequence[SprayArea], surfs: Sequence[ProfileSurface], overrun: float
                   ) -> list[tuple[int, float, float]]:
    """(index of the area, arch middle along its axis, outward sign) of every arch that ends the job.

    An arch is shared when another area's arch lies within a flange and 10 cm of it, the rule
    the planner uses to let neighbouring bays' lines meet there.
    """
    from planner.plan import _arch_coordinates

    coords = [_arch_coordinates(a, s) for a, s in zip(areas, surfs, strict=True)]
    share = 2 * overrun + 0.1
    out = []
    for i, (c0, c1) in enumerate(coords):
        others = [c for j, cc in enumerate(coords) if j != i for c in cc]
        for c, outward in ((c0, -1.0), (c1, 1.0)):
            if not any(abs(c - o) < share for o in others):
                out.append((i, float(c), outward))
    return out


def seam_passes(areas: Sequence[SprayArea], O: np.ndarray, A: np.ndarray, dt: float, params: SprayParams,
                depth: float | None = None, row_step: float = 0.05, s_step: float = 0.1,
                min_gain: float = 0.02, tolerance: float = 0.01) -> list[SeamPass]:
    """The touch-up passes that even the strips along the job's end arches, from the model.

    ``O``, ``A``: the spray-on nozzle poses of the job so far, each held ``dt`` [s]. For each
    arch that ends the job, the thickness they lay is predicted on the bay's surface from the
    arch's middle to ``depth`` (default 3 sigma_ref) inside it, rows ``row_step`` apart, every
    ``s_step`` along the profile. A pass at each offset of ``_OFFSETS`` adds a Gaussian band
    across the arch (the footprint's profile across a straight pass); its speed is chosen to
    make the most of the strip within +-10 %; of the passes within ``tolerance`` of the best
    share, the one whose strip's median lies nearest the target is kept, when it lifts that
    share by ``min_gain`` or more.
    """
    return _choose(areas, _strips(areas, O, A, dt, params, depth, row_step, s_step), params, min_gain, tolerance)


@dataclass(frozen=True)
class _Strip:
    """The strip along one arch that ends the job, as ``seam_passes`` predicts it."""

    area: int       # index into the areas
    arch_x: float   # the arch's middle along the area's axis [m]
    outward: float
    s_range: tuple[float, float]  # the area's profile [m]
    s: np.ndarray   # (ns,) profile positions of its columns [m]
    rows: np.ndarray  # (nr,) distances inside the arch's middle [m]
    P: np.ndarray   # (nr * ns, 3) sample points and their normals
    N: np.ndarray
    W: np.ndarray   # (nr, ns) weights
    t0: np.ndarray  # (nr, ns) what the job lays there [m]


def _strips(areas: Sequence[SprayArea], O: np.ndarray, A: np.ndarray, dt: float, params: SprayParams,
            depth: float | None, row_step: float, s_step: float) -> list[_Strip]:
    """Every arch that ends the job: its strip's sample points and what ``O``, ``A`` lay there."""
    sig = params.sigma_ref
    depth = 3 * sig if depth is None else depth
    surfs = [fit_surface(a.points, a.normals, a.arch_planes) for a in areas]
    rows = np.arange(0.0, depth + 1e-9, row_step)
    out = []
    for i, c, outward in job_end_arches(areas, surfs, params.overrun):
        surf = surfs[i]
        s = np.arange(surf.s_range[0] + 0.5 * s_step, surf.s_range[1], s_step)
        X, S = np.meshgrid(c - outward * rows, s, indexing="ij")
        P, N = surf.sample(X.ravel(), S.ravel(), max(sig, 2 * params.sample_step), 2 * sig)
        t0 = deposit(P, N, O, A, dt, params.flow_rate_m3_s, params.rebound, sig, params.standoff)
        w = np.ones(len(rows))
        w[0] = 0.5  # the arch's middle is the bay's boundary: half its cell is the bay's
        out.append(_Strip(i, float(c), outward, (float(surf.s_range[0]), float(surf.s_range[1])), s, rows, P, N,
                          np.broadcast_to(w[:, None], X.shape), t0.reshape(X.shape)))
    return out


def _choose(areas: Sequence[SprayArea], strips: Sequence[_Strip], params: SprayParams, min_gain: float,
            tolerance: float) -> list[SeamPass]:
    """The pass (offset, speed, the feet's speeds) for each strip, by ``seam_passes``' rule."""
    sig = params.sigma_ref
    T = params.target_thickness
    out = []
    for st in strips:
        i, c, outward, s, rows, W, t0 = st.area, st.arch_x, st.outward, st.s, st.rows, st.W, st.t0
        base = _within(t0, W, T)
        q = (1 - params.rebound) * params.flow_rate_m3_s
        speeds = np.geomspace(params.min_speed, params.max_speed, 60)
        # (share within +-10 %, offset, speed, its median's distance from the target)
        tried = [(w_, f * sig, v, m_) for f in _OFFSETS
                 for w_, v, m_ in _speed_tries(t0, W, T, q * _band(rows, f * sig, sig), speeds)]
        top = max(t[0] for t in tried)
        if top < base + min_gain:
            continue
        # of the passes within ``tolerance`` of the best, the one whose strip's median lies
        # nearest the target: the fastest (until the eleventh session) left the strip at the
        # band's lower edge, and what the model does not see (large_overbreak's end arch: 91-93
        # mm on the rock for 98 % predicted within) took it under
        best = min((t for t in tried if t[0] >= top - tolerance), key=lambda t: (t[3], -t[2]))
        d, v_main = best[1], best[2]
        band = q * _band(rows, d, sig)
        t1 = t0 + band[:, None] / v_main
        # Each wall's foot may take a speed of its own (a stop between the two, 2-3 s): where,
        # on the foot's stretch alone, another speed lifts the share within +-10 % by
        # ``min_gain`` or more, chosen by the same rule.
        foot = _FOOT * sig
        feet = []
        for m in (s < st.s_range[0] + foot, s > st.s_range[1] - foot):
            v_foot = v_main
            if m.any():
                cand = _speed_tries(t0[:, m], W[:, m], T, band, speeds)
                top_f = max(c_[0] for c_ in cand)
                if top_f >= _within(t1[:, m], W[:, m], T) + min_gain:
                    v_foot = min((c_ for c_ in cand if c_[0] >= top_f - tolerance), key=lambda c_: (c_[2], -c_[1]))[1]
                    t1[:, m] = t0[:, m] + band[:, None] / v_foot
            feet.append(float(v_foot))
        lack = float(np.median(T - t0[0])) * 1e3
        out.append(SeamPass(areas[i].id, c + outward * d, c, outward, v_main, base, _within(t1, W, T), lack,
                            (feet[0], feet[1]), foot))
    return out


def _within(t: np.ndarray, W: np.ndarray, target: float) -> float:
    return float(np.sum(W * (np.abs(t - target) <= 0.1 * target)) / np.sum(W))


def _band(rows: np.ndarray, offset: float, sig: float) -> np.ndarray:
    """Across the arch, per row: the Gaussian footprint of a straight pass ``offset`` outside its middle [1/m]."""
    return np.exp(-((rows + offset) ** 2) / (2 * sig * sig)) / (math.sqrt(2 * math.pi) * sig)


def _speed_tries(t0: np.ndarray, W: np.ndarray, target: float, band: np.ndarray, speeds: np.ndarray) -> list:
    """(share within +-10 %, speed, |median - target|) of the strip ``t0`` plus ``band`` / speed, for each speed."""
    out = []
    for v in speeds:
        t1 = t0 + band[:, None] / v
        out.append((_within(t1, W, target), float(v), abs(float(np.median(t1)) - target)))
    return out


def seam_raster(seams: Sequence[SeamPass]):
    """A raster for ``plan_areas``: each seam pass along the profile, each wall from its foot up.

    Each seam of an area is its own layer, so that its speed is its own, and so is each foot's
    stretch that takes a speed of its own.
    """
    by_area: dict[int, list[SeamPass]] = {}
    for sp in seams:
        by_area.setdefault(sp.area_id, []).append(sp)

    def raster(area_id: int, surf: ProfileSurface, arch_x: tuple[float, float], params: SprayParams
               ) -> list[SprayPass]:
        step = params.sample_step
        ns = max(int(np.ceil(surf.profile_length / step)), 1) + 1
        s_line = np.linspace(surf.s_range[0], surf.s_range[1], ns)
        out = []
        for k, seam in enumerate(by_area.get(area_id, [])):
            feet = seam.foot_speeds or (seam.speed, seam.speed)
            for j, side in enumerate((s_line[s_line <= surf.s_apex], s_line[s_line > surf.s_apex][::-1])):
                if len(side) < 2:
                    continue
                P, N = surf.sample(np.full(len(side), seam.x), side, max(params.sigma_ref, 2 * step),
                                   2 * params.sigma_ref)
                P, N = _smooth(P, N, step, max(params.smoothing, params.sigma_ref))
                # the foot's stretch at its own speed (its own layer: a layer keeps one speed)
                n_foot = int(np.count_nonzero(np.abs(side - side[0]) < seam.foot)) if feet[j] != seam.speed else 0
                if n_foot >= 2 and len(side) - n_foot >= 2:
                    out.append(SprayPass(area_id, "line", 3 * k + 1 + j, P[:n_foot], N[:n_foot], feet[j], float("nan")))
                    P, N = P[n_foot:], N[n_foot:]
                out.append(SprayPass(area_id, "line", 3 * k, P, N, seam.speed, float("nan")))
        return out

    return raster


def plan_seam_passes(areas: Sequence[SprayArea], robot, params: SprayParams, trajs: Sequence,
                     keep_off_points: np.ndarray | None = None, on_progress=None, min_gain: float = 0.02):
    """The seam passes the job ``trajs`` (its trajectories so far, in order) leaves to plan.

    Returns the passes and their trajectory, which starts at rest where the last of ``trajs``
    ends (None when no pass is needed). Touch-up parameters: no arch embedding, overrun, foot
    or seam overlap, and no spray through a turn. ``on_progress(done, total)``: as ``plan_areas``.

    Each pass is chosen on the model's band at its speed (``seam_passes``). The strip is then
    predicted again from the trajectory planned for the passes, whose speeds the joint limits
    may have lowered (a slower pass lays more): a pass that no longer lifts its strip's share
    within +-10 % by ``min_gain`` is dropped (``dropped`` says why; it stays in the list) and
    the rest are planned again. ``within_planned`` gives each pass's share so predicted.
    """
    from planner.coverage import nozzle_poses
    from planner.plan import plan_areas

    poses = [nozzle_poses(t, robot)[:2] for t in trajs]
    dt = trajs[0].dt
    # the strips and the rule of ``seam_passes`` with its defaults
    strips = _strips(areas, np.concatenate([o for o, _ in poses]), np.concatenate([a for _, a in poses]), dt,
                     params, depth=None, row_step=0.05, s_step=0.1)
    seams = _choose(areas, strips, params, min_gain, tolerance=0.01)
    by_arch = {(areas[st.area].id, round(st.arch_x, 6)): st for st in strips}
    p = params.replace(embed_arches=False, overrun=0.0, foot_overrun_factor=0.0, seam_overlap_factor=0.0,
                       spray_turnarounds=False)
    dropped: list[SeamPass] = []
    while seams:
        used = {sp.area_id for sp in seams}
        res = plan_areas([a for a in areas if a.id in used], robot, p, home=trajs[-1].positions[-1],
                         keep_off_points=keep_off_points, raster=seam_raster(seams), on_progress=on_progress)
        O3, A3, _ = nozzle_poses(res.trajectory, robot)
        checked = []
        for sp in seams:
            st = by_arch[(sp.area_id, round(sp.arch_x, 6))]
            add = deposit(st.P, st.N, O3, A3, res.trajectory.dt, params.flow_rate_m3_s, params.rebound,
                          params.sigma_ref, params.standoff).reshape(st.t0.shape)
            checked.append(replace(sp, within_planned=_within(st.t0 + add, st.W, params.target_thickness)))
        short = [sp for sp in checked if sp.within_planned < sp.within_before + min_gain]
        if not short:
            return checked + dropped, res.trajectory
        dropped += [replace(sp, dropped=f"the trajectory planned for it would leave {sp.within_planned:.0%} of its "
                                        f"strip within +-10 % ({sp.within_before:.0%} without it){_slowed(res, sp)}")
                    for sp in short]
        seams = [sp for sp in checked if sp not in short]
    return dropped, None


def _slowed(res, sp: SeamPass) -> str:
    """What the joint limits did to the passes of ``sp``'s bay in the plan ``res``, as a clause."""
    bay = next((b for b in res.bays if b.area_id == sp.area_id), None)
    slow = [] if bay is None else [e for e in bay.slowed if e.get("kind") == "line"]
    if not slow:
        return ""
    return "; the joint limits slowed it: " + ", ".join(
        f"{e['requested']:.3f} to {e['speed']:.3f} m/s" for e in slow[:3])
