"""A long tunnel for relocalization (issue 10): niches, cross passages, parked equipment, profile changes.

The heading of ``sim.tunnel`` is 16 m of one profile; a rig that restarts somewhere in a drive
needs a tunnel that is long and locally distinctive the way real ones are. ``LongTunnel`` sweeps
an arch profile (vertical walls to ``wall_height``, semicircular crown) along x whose width and
wall height change between sections (linear ramps), pushes the rock out by a smooth seeded
relief, recesses the walls into niches and cross-passage stubs (wall vertices below the pocket's
height moved outward in y), and adds a ventilation duct (ending at ``duct_end``), a wall pipe,
lamps at irregular spacing and parked equipment (boxes). World frame as ARCHITECTURE.md: x along
the axis, z up, floor z = 0. The LiDAR (VLP-16 pattern, 0.4 deg azimuth as at 20 Hz) is cast
with ``sim.raycast.Raycaster`` and ``sim.sensors.lidar.LidarModel``; poses are the sensor's
``[x, y, z, yaw]`` (roll and pitch zero). Deterministic for ``seed``.

``python -m sim.long_tunnel --out DIR`` writes ``DIR/map.pcd`` (the map: scans every metre along
the centre line merged and voxelised to 0.1 m, like a SLAM map) and ``DIR/poses.json``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from sim.materials import Material

__all__ = ["LongTunnel", "LongTunnelConfig", "drive_poses", "pose_matrix"]


@dataclass(frozen=True)
class LongTunnelConfig:
    """The long tunnel's layout (lengths in m).

    sections: (x_start, width, wall_height) per profile section; the profile ramps linearly over
    ``ramp`` m into the next. niches: (x_start, length, side +1 left / -1 right, depth, height).
    passages: cross-passage stubs, same fields. equipment: (x_centre, y_centre, length, width,
    height, yaw [rad]) boxes on the floor. lamps every ``lamp_spacing`` m, jittered by up to
    1.5 m. relief: rock overbreak amplitude [m].
    """

    length: float = 160.0
    sections: tuple = ((0.0, 7.0, 3.2), (45.0, 8.5, 3.6), (95.0, 6.5, 3.0), (130.0, 8.0, 3.4))
    ramp: float = 6.0
    niches: tuple = ((18.0, 3.0, -1, 1.5, 2.6), (62.0, 4.0, 1, 1.8, 2.8), (104.0, 3.0, -1, 1.4, 2.5),
                     (142.0, 3.5, 1, 1.6, 2.6))
    passages: tuple = ((33.0, 5.0, 1, 9.0, 3.0), (80.0, 5.0, -1, 9.0, 3.0), (120.0, 5.0, 1, 9.0, 2.9))
    equipment: tuple = ((52.0, -2.3, 7.0, 2.4, 2.8, 0.05), (112.0, 2.0, 5.0, 2.2, 2.4, -0.08),
                        (150.0, -2.2, 3.0, 1.8, 1.8, 0.0))
    duct_end: float = 125.0
    lamp_spacing: float = 11.0
    relief: float = 0.15
    grid: float = 0.25
    seed: int = 7

    def validate(self) -> None:
        """Sections sorted inside the length, features inside it, positive sizes."""
        xs = [s[0] for s in self.sections]
        if not self.length > 20 or xs[0] != 0.0 or xs != sorted(xs) or xs[-1] >= self.length:
            raise BadInput("LongTunnelConfig", f"need length > 20 m and sections sorted from x = 0 inside it, "
                                               f"got length {self.length}, sections at {xs}")
        for name in ("niches", "passages"):
            for n in getattr(self, name):
                if not (0 <= n[0] and n[0] + n[1] <= self.length and n[1] > 0 and n[3] > 0 and n[2] in (-1, 1)):
                    raise BadInput("LongTunnelConfig", f"{name} entry {n} outside [0, {self.length}] or bad side")
        if not (self.grid > 0 and self.relief >= 0 and self.lamp_spacing > 2 and self.ramp > 0):
            raise BadInput("LongTunnelConfig", "need grid > 0, relief >= 0, lamp_spacing > 2, ramp > 0")

    def __post_init__(self) -> None:
        self.validate()

    def profile_at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Width and wall height [m] at ``x`` (linear ramps of ``ramp`` m between sections)."""
        x = np.asarray(x, float)
        w = np.full(x.shape, self.sections[0][1])
        h = np.full(x.shape, self.sections[0][2])
        for (_, w0, h0), (x1, w1, h1) in zip(self.sections[:-1], self.sections[1:], strict=True):
            a = np.clip((x - x1) / self.ramp, 0.0, 1.0)
            w = np.where(x >= x1, w0 + a * (w1 - w0), w)
            h = np.where(x >= x1, h0 + a * (h1 - h0), h)
        return w, h


def pose_matrix(pose) -> np.ndarray:
    """4x4 ``T_world_sensor`` of ``[x, y, z, yaw]`` (roll and pitch zero)."""
    x, y, z, yaw = (float(v) for v in pose)
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [x, y, z]
    return T


def _box(centre, size, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) and triangles (12, 3) of a box standing at ``centre`` = (x, y, z_bottom)."""
    lx, ly, lz = size
    c = np.array([[sx * lx / 2, sy * ly / 2, sz * lz] for sx in (-1, 1) for sy in (-1, 1) for sz in (0, 1)])
    R = pose_matrix([0, 0, 0, yaw])[:3, :3]
    v = c @ R.T + np.asarray(centre, float)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def _tube(path: np.ndarray, radius: float, segments: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A tube of ``radius`` around a polyline ``path`` (M, 3) running along x."""
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([np.zeros_like(a), radius * np.cos(a), radius * np.sin(a)], axis=1)
    v = (path[:, None, :] + ring[None]).reshape(-1, 3)
    f = []
    for i in range(len(path) - 1):
        for j in range(segments):
            a0, a1 = i * segments + j, i * segments + (j + 1) % segments
            b0, b1 = a0 + segments, a1 + segments
            f += [[a0, b0, b1], [a0, b1, a1]]
    return v, np.array(f)


@dataclass
class _Mesh:
    vertices: np.ndarray
    triangles: np.ndarray
    materials: np.ndarray
    instances: np.ndarray = field(default=None)


class LongTunnel:
    """The mesh, a ray caster and a VLP-16 model for one ``LongTunnelConfig``."""

    def __init__(self, config: LongTunnelConfig = LongTunnelConfig(), lidar=None) -> None:
        from sim.raycast import Raycaster
        from sim.scene import load_scene
        from sim.sensors.lidar import LidarModel

        self.config = config
        self.mesh = self._build()
        self.raycaster = Raycaster(self.mesh)
        if lidar is None:
            lidar = load_scene({"sensors": {"lidar": {"preset": "vlp16", "azimuth_step_deg": 0.4}}}).sensors.lidar
        self.lidar = LidarModel(lidar)

    def _build(self) -> _Mesh:
        cfg = self.config
        rng = np.random.default_rng(cfg.seed)
        xs = np.arange(0.0, cfg.length + 1e-9, cfg.grid)
        w, h = cfg.profile_at(xs)
        n_wall, n_arc = 16, 28
        # profile parameter: right wall foot -> up -> crown arc -> left wall down to the foot
        parts = []
        for i in range(len(xs)):
            r = w[i] / 2
            zw = np.linspace(0.0, h[i], n_wall, endpoint=False)
            th = np.linspace(-np.pi / 2, np.pi / 2, n_arc, endpoint=False)
            right = np.stack([-np.full(n_wall, r), zw, -np.ones(n_wall), np.zeros(n_wall)], 1)
            arc = np.stack([r * np.sin(th), h[i] + r * np.cos(th), np.sin(th), np.cos(th)], 1)
            left = np.stack([np.full(n_wall + 1, r), np.linspace(h[i], 0.0, n_wall + 1),
                             np.ones(n_wall + 1), np.zeros(n_wall + 1)], 1)
            parts.append(np.vstack([right, arc, left]))
        P = np.stack(parts)  # (nx, ns, 4): y, z, ny, nz
        ns = P.shape[1]
        s = np.linspace(0, 1, ns)
        # smooth relief: 24 plane cosine waves in (x, s * 20 m), 2-12 m wavelengths
        X, S = np.meshgrid(xs, s * 20.0, indexing="ij")
        relief = np.zeros_like(X)
        for _ in range(24):
            k = 2 * np.pi / rng.uniform(2.0, 12.0)
            a = rng.uniform(0, 2 * np.pi)
            relief += np.cos(k * (np.cos(a) * X + np.sin(a) * S) + rng.uniform(0, 2 * np.pi))
        relief = cfg.relief * (relief - relief.min()) / (relief.max() - relief.min())
        y = P[..., 0] + relief * P[..., 2]
        z = P[..., 1] + relief * P[..., 3]
        wall = np.abs(P[..., 2]) > 0.99
        for x0, length, side, depth, height in cfg.niches + cfg.passages:
            m = wall & (np.sign(P[..., 0]) == side) & (z < height) & \
                (X >= x0) & (X <= x0 + length)
            y = np.where(m, y + side * depth, y)
        V = np.stack([np.broadcast_to(xs[:, None], y.shape), y, z], -1).reshape(-1, 3)
        ii, jj = np.meshgrid(np.arange(len(xs) - 1), np.arange(ns - 1), indexing="ij")
        a = (ii * ns + jj).ravel()
        F = np.concatenate([np.stack([a, a + ns, a + ns + 1], 1), np.stack([a, a + ns + 1, a + 1], 1)])
        verts, tris, mats = [V], [F], [np.full(len(F), Material.ROCK)]

        def add(v, f, mat):
            tris.append(f + sum(len(q) for q in verts))
            verts.append(v)
            mats.append(np.full(len(f), mat))

        half = float(w.max()) / 2 + 12.0
        add(np.array([[0, -half, 0], [cfg.length, -half, 0], [cfg.length, half, 0], [0, half, 0]], float),
            np.array([[0, 1, 2], [0, 2, 3]]), Material.FLOOR)
        xd = np.arange(0.0, cfg.duct_end + 1e-9, 1.0)
        if len(xd) >= 2:
            wd, hd = cfg.profile_at(xd)
            add(*_tube(np.stack([xd, wd / 2 - 1.3, hd + 0.55 * wd / 2], 1), 0.4, 12), Material.DUCT)
        xp = np.arange(12.0, cfg.length + 1e-9, 1.0)
        wp, _ = cfg.profile_at(xp)
        add(*_tube(np.stack([xp, -(wp / 2 - 0.2), np.full(len(xp), 1.2)], 1), 0.08, 8), Material.PIPE)
        xl = np.arange(4.0, cfg.length - 2, cfg.lamp_spacing) + rng.uniform(-1.5, 1.5, int(np.ceil(
            (cfg.length - 6) / cfg.lamp_spacing)))[: len(np.arange(4.0, cfg.length - 2, cfg.lamp_spacing))]
        for k, xk in enumerate(xl):
            side = 1 if k % 2 else -1
            wk, hk = cfg.profile_at(np.array([xk]))
            add(*_box((xk, side * (wk[0] / 2 - 0.15), hk[0] - 0.4), (0.5, 0.25, 0.25), 0.0), Material.LAMP)
        for xc, yc, lx, ly, lz, yaw in cfg.equipment:
            add(*_box((xc, yc, 0.0), (lx, ly, lz), yaw), Material.ARCH)
            add(*_box((xc + 0.3 * lx, yc, lz), (0.3 * lx, ly * 0.9, 0.8), yaw), Material.ARCH)  # cab
        Vall = np.vstack(verts)
        Fall = np.vstack(tris)
        Mall = np.concatenate(mats).astype(np.uint8)
        return _Mesh(Vall, Fall, Mall, np.full(len(Fall), -1, np.int16))

    def scan_at(self, pose, seed: int = 0):
        """One VLP-16 frame (``sim.LidarScan``, points in the sensor frame) at ``[x, y, z, yaw]``."""
        return self.lidar.scan(self.raycaster, pose_matrix(pose), np.random.default_rng(seed))

    def centre_line(self, spacing: float = 1.0, height: float = 2.0) -> np.ndarray:
        """(M, 4) poses on the centre line every ``spacing`` m, ``height`` m above the floor, yaw 0."""
        x = np.arange(2.0, self.config.length - 2.0, spacing)
        return np.stack([x, np.zeros_like(x), np.full_like(x, height), np.zeros_like(x)], 1)

    def build_map(self, spacing: float = 1.0, voxel: float = 0.1, seed: int = 10_000) -> tuple[np.ndarray, np.ndarray]:
        """Map points (N, 3) float32 [m] and intensity (N,): scans along the centre line, voxelised."""
        pts, inten = [], []
        for k, pose in enumerate(self.centre_line(spacing)):
            sc = self.scan_at(pose, seed + k)
            T = pose_matrix(pose)
            pts.append(sc.points @ T[:3, :3].T + T[:3, 3])
            inten.append(sc.intensity)
        P = np.vstack(pts)
        I = np.concatenate(inten)
        key = np.floor(P / voxel).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        first.sort()
        return P[first].astype(np.float32), I[first].astype(np.float32)


def drive_poses(config: LongTunnelConfig, n: int, seed: int, height: float = 2.0,
                lateral: float = 1.2, yaw_deg: float = 12.0) -> np.ndarray:
    """(n, 4) seeded sensor poses of a rig anywhere in the drive.

    x uniform in [4, length - 4], y within +-``lateral`` m of the centre line, ``height``
    +- 0.1 m above the floor, yaw within +-``yaw_deg``.
    """
    rng = np.random.default_rng(seed)
    x = rng.uniform(4.0, config.length - 4.0, n)
    return np.stack([x, rng.uniform(-lateral, lateral, n), height + rng.uniform(-0.1, 0.1, n),
                     np.radians(rng.uniform(-yaw_deg, yaw_deg, n))], 1)


def main(argv=None) -> int:
    """Write the long tunnel's map (PCD) and a held-out drive's scans and poses."""
    from sim.pcd import pcd_bytes

    ap = argparse.ArgumentParser(prog="python -m sim.long_tunnel", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scans", type=int, default=5, help="held-out scans to write (seed 900+)")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    t = LongTunnel()
    P, I = t.build_map()
    (a.out / "map.pcd").write_bytes(pcd_bytes(P, I, np.zeros(len(P), np.uint16)))
    poses = drive_poses(t.config, a.scans, seed=900)
    rows = []
    for k, pose in enumerate(poses):
        sc = t.scan_at(pose, seed=900 + k)
        name = f"scan_{k:03d}.pcd"
        (a.out / name).write_bytes(pcd_bytes(sc.points, sc.intensity, sc.ring))
        rows.append({"scan": name, "pose": [float(v) for v in pose]})
    (a.out / "poses.json").write_text(json.dumps({"frame": "world", "poses": rows}, indent=1))
    print(f"wrote {a.out / 'map.pcd'} ({len(P)} points) and {len(rows)} scans")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
