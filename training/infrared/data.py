"""Simulated infrared data sets: random tunnels, obstacles and carrier poses, with boxes and classes.

Each scene draws a tunnel (width 7-10 m, its own seed), 0-4 obstacles (``sim.obstacles.
random_obstacles``), air temperature and mist; each of its frames a carrier pose (x 0-1 m,
y +-0.8 m, yaw +-0.08 rad) and a noise std in [5, 20]. Images are stored as the safety frame
sees them: after the fast hybrid denoising (perception.safety.HybridDenoiser.fast).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["CLASSES", "render_ir_set", "load_ir_set"]

CLASSES = ("person", "machine", "obstacle")


def _scene_frames(job) -> tuple[list, list, list]:
    import sim
    from perception.safety.denoise import HybridDenoiser
    from sim.obstacles import random_obstacles
    from sim.safety_world import SafetyWorld
    from sim.sensors.infrared import InfraredModel

    seed, frames = job
    rng = np.random.default_rng(seed)
    width = float(rng.uniform(7.0, 10.0))
    n = int(rng.choice([0, 1, 2, 2, 3, 3, 4]))
    obstacles = random_obstacles(rng, n, (4.5, 15.5), width / 2)
    scene = sim.load_scene({"seed": int(seed % 2**31), "tunnel": {"width": width, "length": 20.0,
                                                                  "wall_height": float(rng.uniform(3.0, 4.5))},
                            "obstacles": [{"kind": o.kind, "position": list(o.position), "yaw": o.yaw}
                                          for o in obstacles]})
    ir = InfraredModel(ambient=float(rng.uniform(16, 26)), extinction=float(rng.uniform(0.01, 0.08)))
    den = HybridDenoiser.fast()
    world = None
    imgs, boxes, classes = [], [], []
    for f in range(frames):
        pose = (float(rng.uniform(0, 1)), float(rng.uniform(-0.8, 0.8)), 0.0, float(rng.uniform(-0.08, 0.08)))
        world = SafetyWorld(scene, infrared=ir, base_pose=pose, tunnel=None if world is None else world.tunnel)
        frame = world.frame(f, noise_std=float(rng.uniform(5, 20)))
        imgs.append(den(frame.infrared.image))
        boxes.append(frame.infrared.boxes.astype(np.float32))
        classes.append(np.array([CLASSES.index(world.obstacles[k].label) for k in frame.infrared.box_obstacles],
                                np.int64))
    return imgs, boxes, classes


def render_ir_set(path: str | Path, scenes: int, frames: int, seed: int, workers: int = 2) -> Path:
    """Render ``scenes`` x ``frames`` images into one ``.npz`` (images, boxes, classes, counts)."""
    from concurrent.futures import ProcessPoolExecutor

    jobs = [(seed * 100003 + s, frames) for s in range(scenes)]
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            parts = list(ex.map(_scene_frames, jobs))
    else:
        parts = [_scene_frames(j) for j in jobs]
    imgs = [i for p in parts for i in p[0]]
    boxes = [b for p in parts for b in p[1]]
    classes = [c for p in parts for c in p[2]]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    counts = np.array([len(b) for b in boxes])
    np.savez_compressed(path, images=np.stack(imgs), boxes=np.concatenate(boxes).reshape(-1, 4),
                        classes=np.concatenate(classes).reshape(-1), counts=counts)
    return path


def load_ir_set(path: str | Path) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Images (N, H, W) uint8, per image boxes (K, 4) [px] and classes (K,)."""
    z = np.load(path)
    cut = np.cumsum(z["counts"])[:-1]
    return z["images"], np.split(z["boxes"], cut), np.split(z["classes"], cut)
