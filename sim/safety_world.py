"""The carrier's safety sensors in a scene: an infrared camera and two 4D radars (seed 001).

Mounted as in the seed (section 5.1), on the carrier's front at ``HEAD_X`` ahead of
``base_link``: two radars 200 mm apart, yawed +-10 deg, their centres 457.5 mm above the
ground; the infrared camera 550 mm above the ground between them. ``SafetyWorld`` casts rays
against the tunnel plus the scene's obstacles; ``write_safety_capture`` adds ``safety/`` to a
capture folder (docs/safety.md).
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from sim.obstacles import Obstacle, obstacle_mesh
from sim.raycast import Raycaster
from sim.sensors.infrared import InfraredImage, InfraredModel
from sim.sensors.poses import T_world_base
from sim.sensors.radar import RadarModel, RadarScan, radar_pcd_bytes
from sim.tunnel import build_tunnel

__all__ = ["HEAD_X", "OBSTACLE_BASE", "SafetyFrame", "SafetyWorld", "safety_mounts", "write_safety_capture"]

HEAD_X = 3.0  # [m] sensor head ahead of base_link (the carrier's front)
OBSTACLE_BASE = 1000  # instance id of obstacle k is OBSTACLE_BASE + k


def _yaw(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def safety_mounts(head_x: float = HEAD_X) -> dict[str, np.ndarray]:
    """4x4 ``T_base_link_sensor`` of ``radar_left``, ``radar_right`` and ``infrared`` (optical frame)."""
    out = {}
    for name, y, yaw in (("radar_left", 0.1, np.radians(10.0)), ("radar_right", -0.1, np.radians(-10.0))):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = _yaw(yaw), (head_x, y, 0.4575)
        out[name] = T
    pitch = np.radians(2.0)  # looking slightly down
    R_body = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]])
    R_opt = np.array([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]])  # optical z forward, x right, y down
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_body @ R_opt, (head_x, 0.0, 0.55)
    out["infrared"] = T
    return out


class SafetyFrame:
    """One synchronous frame: ``infrared`` (``InfraredImage`` or None), ``radars`` {name: ``RadarScan``}."""

    def __init__(self, infrared: InfraredImage, radars: dict[str, RadarScan]) -> None:
        self.infrared, self.radars = infrared, radars


class SafetyWorld:
    """Tunnel + obstacles + the carrier's safety sensors; build once, render many frames.

    Args:
        scene: a validated ``Scene`` (its ``obstacles`` and ``rig.base_pose`` are used).
        infrared: the camera model (default ``InfraredModel()``); radar: the radar model.
        base_pose: override of ``rig.base_pose`` [x, y, z, yaw].
        speed: carrier speed along its x [m/s] (Doppler of static things).

    """

    def __init__(self, scene, infrared: InfraredModel | None = None, radar: RadarModel | None = None,
                 base_pose=None, speed: float = 0.0, tunnel=None) -> None:
        self.scene = scene
        self.tunnel = tunnel if tunnel is not None else build_tunnel(scene)
        self.obstacles: tuple[Obstacle, ...] = tuple(scene.obstacles)
        v, tri = [self.tunnel.vertices], [self.tunnel.triangles]
        mats, insts = [self.tunnel.materials], [self.tunnel.instances]
        off = len(self.tunnel.vertices)
        for k, ob in enumerate(self.obstacles):
            ov, ot = obstacle_mesh(ob)
            v.append(ov)
            tri.append(ot + off)
            off += len(ov)
            mats.append(np.full(len(ot), 200, np.uint8))
            insts.append(np.full(len(ot), OBSTACLE_BASE + k, np.int16))
        mesh = SimpleNamespace(vertices=np.vstack(v), triangles=np.vstack(tri),
                               materials=np.concatenate(mats).astype(np.uint8),
                               instances=np.concatenate(insts).astype(np.int16))
        self.caster = Raycaster(mesh)
        self.infrared = infrared if infrared is not None else InfraredModel()
        self.radar = radar if radar is not None else RadarModel()
        self.base_pose = tuple(scene.rig.base_pose if base_pose is None else base_pose)
        self.T_world_base = T_world_base(self.base_pose)
        self.mounts = safety_mounts()
        self.speed = float(speed)

    def rng(self, *stream: int) -> np.random.Generator:
        """Seeded by the scene seed and ``stream``."""
        return np.random.default_rng(np.random.SeedSequence([int(self.scene.seed), 9, *stream]))

    def frame(self, index: int = 0, noise_std: float | None = None, infrared: bool = True) -> SafetyFrame:
        """Frame ``index`` (its noise seeded by scene seed and index); ``infrared=False``: radars only."""
        temps = np.array([ob.temperature for ob in self.obstacles]) + self.rng(index, 0).uniform(
            -2.0, 2.0, len(self.obstacles))
        ir = None
        if infrared:
            ir = self.infrared.render(self.caster, self.T_world_base @ self.mounts["infrared"], self.rng(index, 1),
                                      temps, OBSTACLE_BASE, noise_std)
        v_world = self.T_world_base[:3, :3] @ np.array([self.speed, 0.0, 0.0])
        half = self.scene.tunnel.width / 2
        radars = {name: self.radar.scan(self.caster, self.T_world_base @ self.mounts[name], self.rng(index, 2 + i),
                                        OBSTACLE_BASE, half, v_world)
                  for i, name in enumerate(("radar_left", "radar_right"))}
        return SafetyFrame(ir, radars)

    def truth(self) -> dict:
        """Obstacles in ``world`` and ``base_link``, with the truth distance from the radar centre.

        Distance as seed 001 defines it: from the radar origin (the midpoint of the two radars) to
        the nearest point of the obstacle, in the horizontal plane [m].
        """
        T_base_world = np.linalg.inv(self.T_world_base)
        centre = (self.mounts["radar_left"][:3, 3] + self.mounts["radar_right"][:3, 3]) / 2
        out = []
        for k, ob in enumerate(self.obstacles):
            fp = ob.footprint()
            fp_base = (np.c_[fp, np.zeros(len(fp)), np.ones(len(fp))] @ T_base_world.T)[:, :2]
            pos = T_base_world @ np.r_[ob.position, 1.0]
            out.append({**ob.to_dict(), "index": k, "position_base_link": pos[:3].round(4).tolist(),
                        "footprint_base_link": fp_base.round(4).tolist(),
                        "distance": round(float(polygon_distance(centre[:2], fp_base)), 4)})
        return {"obstacles": out, "radar_origin_base_link": centre.tolist(), "base_pose": list(self.base_pose),
                "tunnel_half_width": self.scene.tunnel.width / 2}


def polygon_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance [m] from 2-D point ``p`` to the closed polygon ``poly`` (n, 2) (0 inside)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
    d = np.linalg.norm(a + s[:, None] * ab - p, axis=1).min()
    x, y = poly[:, 0], poly[:, 1]
    inside = False
    for i in range(len(poly)):
        j = i - 1
        if (y[i] > p[1]) != (y[j] > p[1]) and p[0] < x[i] + (p[1] - y[i]) * (x[j] - x[i]) / (y[j] - y[i]):
            inside = not inside
    return 0.0 if inside else float(d)


def write_safety_capture(world: SafetyWorld, out_dir: str | Path, frames: int = 1, noise_std: float | None = None,
                         progress=None) -> Path:
    """Write ``out_dir/safety/`` with ``frames`` frames; returns that folder.

    Files: ``safety.json`` (mounts, intrinsics, frames), ``truth.json``, the
    infrared PNGs (``infrared/NNN.png``, clean ones under ``truth/``) and the radar PCDs
    (``radar/NNN_left.pcd``, ``radar/NNN_right.pcd``: x y z doppler snr in each radar's frame).
    """
    import cv2

    root = Path(out_dir) / "safety"
    for sub in ("infrared", "radar", "truth"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    items, boxes = [], {}
    for i in range(frames):
        f = world.frame(i, noise_std)
        ir_rel = f"safety/infrared/{i:03d}.png"
        cv2.imwrite(str(Path(out_dir) / ir_rel), f.infrared.image)
        cv2.imwrite(str(root / "truth" / f"{i:03d}_clean.png"), f.infrared.clean)
        entry = {"id": i, "time": round(0.1 * i, 3), "infrared": ir_rel}
        for name, scan in f.radars.items():
            rel = f"safety/radar/{i:03d}_{name.split('_')[1]}.pcd"
            (Path(out_dir) / rel).write_bytes(radar_pcd_bytes(scan))
            entry[name] = rel
        items.append(entry)
        boxes[ir_rel] = [{"box": b.tolist(), "obstacle": int(k), "class": world.obstacles[int(k)].label}
                         for b, k in zip(f.infrared.boxes, f.infrared.box_obstacles, strict=True)]
        if progress is not None:
            progress(i + 1, frames)
    meta = {"frame": "base_link", "mounts": {k: v.round(6).tolist() for k, v in world.mounts.items()},
            "infrared": {"K": world.infrared.K.round(6).tolist(), "width": world.infrared.width,
                         "height": world.infrared.height},
            "carrier": {"width": 2.6}, "roadway": {"width": world.scene.tunnel.width}, "frames": items}
    (root / "safety.json").write_text(json.dumps(meta, indent=1), encoding="utf-8")
    truth = {**world.truth(), "boxes": boxes}
    (root / "truth.json").write_text(json.dumps(truth, indent=1), encoding="utf-8")
    return root
