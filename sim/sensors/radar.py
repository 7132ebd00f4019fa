"""A 4D millimetre-wave radar: sparse returns with range, azimuth, elevation and Doppler.

Seed 001 names its noise: large-scale (ghost regions from multipath off the tunnel walls,
continuous layers of ground reflection) and small-scale (random droplet returns from mist and
dust, hardware outliers). Each frame casts a jittered grid of rays over the field of view and
keeps a hit with a detection probability by what it hit; range error grows with range
(``range_noise + range_noise_per_m * r``), angles get their own noise. Then the extras are
added: multipath ghosts (hits mirrored across the nearer wall, or seen at twice the range),
floor reflections mirrored below the floor and a ground layer, droplets and outliers.
Every point carries a truth label (``LABELS``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["LABELS", "RadarModel", "RadarScan", "radar_pcd_bytes"]

# truth label per point: >= 0 the obstacle index, else one of these
LABELS = {"surface": -1, "ghost": -2, "ground": -3, "clutter": -4}


@dataclass(frozen=True)
class RadarScan:
    """One radar frame.

    points: (N, 3) float32 in the radar frame (x forward, z up) [m]; doppler: (N,) float32
    radial velocity [m/s] (> 0 moving away); snr: (N,) float32 [dB]; label: (N,) int16 truth
    (``LABELS``, or the obstacle index); T_world_radar: 4x4 pose [m].
    """

    points: np.ndarray
    doppler: np.ndarray
    snr: np.ndarray
    label: np.ndarray
    T_world_radar: np.ndarray

    def validate(self) -> None:
        """One row per point in every array; ``BadInput`` otherwise."""
        n = len(self.points)
        if self.points.shape != (n, 3) or any(len(a) != n for a in (self.doppler, self.snr, self.label)):
            raise BadInput("RadarScan", f"points {self.points.shape}, doppler {self.doppler.shape}, snr "
                           f"{self.snr.shape}, label {self.label.shape} must agree")

    def points_world(self) -> np.ndarray:
        """(N, 3) points in ``world`` [m]."""
        return self.points @ self.T_world_radar[:3, :3].T + self.T_world_radar[:3, 3]


class RadarModel:
    """Field of view, resolution and noise of one radar (defaults: a 77 GHz 4D imaging radar).

    Args:
        azimuth_deg, elevation_deg: half fields of view [deg]; azimuth_step_deg,
        elevation_step_deg: ray grid [deg]; max_range [m]; range_noise [m] and
        range_noise_per_m [m/m]: range error std; azimuth_noise_deg, elevation_noise_deg:
        angle error std; doppler_noise [m/s]; p_obstacle, p_surface, p_floor: detection
        probabilities; ghost_rate, mirror_rate: shares of obstacle hits that make a multipath
        ghost and a below-floor mirror; droplets, outliers: mean counts per frame.

    """

    def __init__(self, azimuth_deg: float = 50.0, elevation_deg: float = 12.0, azimuth_step_deg: float = 0.6,
                 elevation_step_deg: float = 1.2, max_range: float = 30.0, range_noise: float = 0.01,
                 range_noise_per_m: float = 0.0015, azimuth_noise_deg: float = 0.15,
                 elevation_noise_deg: float = 0.25, doppler_noise: float = 0.03, p_obstacle: float = 0.75,
                 p_surface: float = 0.12, p_floor: float = 0.04, ghost_rate: float = 0.12,
                 mirror_rate: float = 0.2, droplets: float = 60.0, outliers: float = 8.0) -> None:
        if not (0 < azimuth_deg <= 90 and 0 < elevation_deg <= 45 and max_range > 0 and range_noise >= 0
                and azimuth_step_deg > 0 and elevation_step_deg > 0):
            raise BadInput("RadarModel", f"need 0 < azimuth_deg <= 90, 0 < elevation_deg <= 45, steps > 0, "
                           f"max_range > 0; got {azimuth_deg}, {elevation_deg}, {max_range}")
        self.azimuth, self.elevation = np.radians(azimuth_deg), np.radians(elevation_deg)
        self.az_step, self.el_step = np.radians(azimuth_step_deg), np.radians(elevation_step_deg)
        self.max_range, self.range_noise, self.range_noise_per_m = max_range, range_noise, range_noise_per_m
        self.az_noise, self.el_noise = np.radians(azimuth_noise_deg), np.radians(elevation_noise_deg)
        self.doppler_noise = doppler_noise
        self.p_obstacle, self.p_surface, self.p_floor = p_obstacle, p_surface, p_floor
        self.ghost_rate, self.mirror_rate = ghost_rate, mirror_rate
        self.droplets, self.outliers = droplets, outliers

    def scan(self, caster, T_world_radar: np.ndarray, rng: np.random.Generator, obstacle_base: int,
             half_width: float, velocity_world: np.ndarray | None = None) -> RadarScan:
        """One frame from ``T_world_radar``; ``half_width`` puts the walls for multipath at y = +-it [m].

        ``velocity_world`` (3,) is the radar's own velocity [m/s] (Doppler of static things).
        """
        az = np.arange(-self.azimuth, self.azimuth + 1e-9, self.az_step)
        el = np.arange(-self.elevation, self.elevation + 1e-9, self.el_step)
        A, E = np.meshgrid(az, el)
        A = A.ravel() + rng.uniform(-0.5, 0.5, A.size) * self.az_step
        E = E.ravel() + rng.uniform(-0.5, 0.5, E.size) * self.el_step
        d_r = np.c_[np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)]
        R, o = T_world_radar[:3, :3], T_world_radar[:3, 3]
        hits = caster.cast(o, d_r @ R.T)
        t = hits.t
        ok = np.isfinite(t) & (t < self.max_range) & (t > 0.2)
        inst = hits.instance.astype(np.int64)
        obst = np.where(inst >= obstacle_base, inst - obstacle_base, -1)
        floor = hits.material == 1
        p = np.where(obst >= 0, self.p_obstacle, np.where(floor, self.p_floor, self.p_surface))
        cosi = np.abs(np.einsum("ij,ij->i", hits.normal, d_r @ R.T))
        keep = ok & (rng.random(len(t)) < p * (0.3 + 0.7 * cosi))
        r, a, e = t[keep], A[keep], E[keep]
        label = np.where(obst[keep] >= 0, obst[keep], np.where(floor[keep], LABELS["ground"], LABELS["surface"]))
        n = len(r)
        r = r + rng.normal(0, 1, n) * (self.range_noise + self.range_noise_per_m * r)
        a = a + rng.normal(0, self.az_noise, n)
        e = e + rng.normal(0, self.el_noise, n)
        pts = r[:, None] * np.c_[np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]
        snr = 10 + 20 * np.log10(np.maximum(1.0, 30.0 / np.maximum(r, 0.5))) + rng.normal(0, 2, n)
        snr = snr + np.where(label >= 0, 6.0, 0.0)
        real_world = pts @ R.T + o
        extra_world, extra_label = self._large_scale(real_world, label, rng, half_width, o)
        small = self._small_scale(rng)
        small_world = small @ R.T + o
        pw = np.vstack([real_world, extra_world, small_world])
        lab = np.r_[label, extra_label, np.full(len(small), LABELS["clutter"])].astype(np.int16)
        pr = (pw - o) @ R
        rng_r = np.linalg.norm(pr, axis=1)
        u = pr / np.maximum(rng_r, 1e-9)[:, None]
        v_self = np.zeros(3) if velocity_world is None else np.asarray(velocity_world, float) @ R
        doppler = -(u @ v_self) + rng.normal(0, self.doppler_noise, len(pr))
        drop = lab == LABELS["clutter"]
        doppler[drop] += rng.normal(0, 0.6, int(drop.sum()))  # falling, swirling droplets
        snr_all = np.r_[snr, rng.uniform(3, 12, len(pr) - n)]
        scan = RadarScan(pr.astype(np.float32), doppler.astype(np.float32), snr_all.astype(np.float32), lab,
                         np.array(T_world_radar, float))
        scan.validate()
        return scan

    def _large_scale(self, pw: np.ndarray, label: np.ndarray, rng, half_width: float, o: np.ndarray):
        solid = label >= 0
        idx = np.flatnonzero(solid | (label == LABELS["surface"]))
        out, lab = [], []
        g = idx[rng.random(len(idx)) < self.ghost_rate]
        if len(g):
            ghost = pw[g].copy()
            side = np.where(ghost[:, 1] >= 0, 1.0, -1.0)
            # off the wall and back: obstacles seen mirrored behind the nearer wall; a wall's own
            # returns (already at the wall) only come back at twice the range
            mirror = (rng.random(len(g)) < 0.6) & solid[g]
            ghost[mirror, 1] = 2 * side[mirror] * half_width - ghost[mirror, 1]  # via the wall
            ghost[~mirror] = o + 2.0 * (ghost[~mirror] - o)  # double bounce: twice the range
            out.append(ghost)
            lab.append(np.full(len(g), LABELS["ghost"]))
        m = np.flatnonzero(solid)
        m = m[rng.random(len(m)) < self.mirror_rate]
        if len(m):
            below = pw[m].copy()
            below[:, 2] = -below[:, 2]  # seen via the floor
            out.append(below)
            lab.append(np.full(len(m), LABELS["ground"]))
        k = rng.poisson(40)
        if k:  # a continuous layer of floor returns ahead of the carrier
            rr = rng.uniform(1.0, min(self.max_range, 20.0), k)
            aa = rng.uniform(-self.azimuth, self.azimuth, k)
            layer = np.c_[o[0] + rr * np.cos(aa), o[1] + rr * np.sin(aa), rng.normal(0.0, 0.03, k)]
            out.append(layer)
            lab.append(np.full(k, LABELS["ground"]))
        if not out:
            return np.zeros((0, 3)), np.zeros(0, np.int64)
        return np.vstack(out), np.concatenate(lab)

    def _small_scale(self, rng) -> np.ndarray:
        k = rng.poisson(self.droplets)
        r = rng.uniform(0.5, 12.0, k)
        a = rng.uniform(-self.azimuth, self.azimuth, k)
        e = rng.uniform(-self.elevation, self.elevation, k)
        drops = r[:, None] * np.c_[np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]
        j = rng.poisson(self.outliers)
        r = rng.uniform(0.3, self.max_range, j)
        a = rng.uniform(-self.azimuth, self.azimuth, j)
        e = rng.uniform(-self.elevation, self.elevation, j)
        wild = r[:, None] * np.c_[np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]
        return np.vstack([drops, wild])


def radar_pcd_bytes(scan: RadarScan) -> bytes:
    """The scan as PCD v0.7 binary: x y z doppler snr (float32), radar frame."""
    arr = np.empty(len(scan.points), np.dtype([(k, "<f4") for k in ("x", "y", "z", "doppler", "snr")]))
    for i, k in enumerate("xyz"):
        arr[k] = scan.points[:, i]
    arr["doppler"], arr["snr"] = scan.doppler, scan.snr
    n = len(arr)
    head = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z doppler snr\n"
            "SIZE 4 4 4 4 4\nTYPE F F F F F\nCOUNT 1 1 1 1 1\n"
            f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n")
    return head.encode("ascii") + arr.tobytes()
