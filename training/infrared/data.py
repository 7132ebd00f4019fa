"""Simulated infrared data sets: random tunnels, obstacles and carrier poses, with boxes and classes.

Each scene draws a tunnel (width 7-10 m, its own seed), 0-4 obstacles (``sim.obstacles.
random_obstacles``), air temperature and mist; each of its frames a carrier pose (x 0-1 m,
y +-0.8 m, yaw +-0.08 rad) and a noise std in [5, 20]. Images are stored as the safety frame
sees them: after the fast hybrid denoising (perception.safety.HybridDenoiser.fast).

Beside each box the set keeps the obstacle's kind and its thermal contrast: the absolute
difference of the median clean (noise-free) grey level over the obstacle's visible pixels and
over the background pixels within 3 px around them. A board at the rock's temperature (boards
are 24 +- 2 C, rock 22 +- 1.5 C, mist pulls both toward the air) has a contrast near 0: it is
not in the image at all, only in the truth (see ``training.infrared.evaluate``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["CLASSES", "KIND_NAMES", "box_contrast", "concat_ir_sets", "load_ir_meta", "load_ir_set", "render_ir_set"]

CLASSES = ("person", "machine", "obstacle")
KIND_NAMES = ("person", "board", "bottle", "machine")


def box_contrast(clean: np.ndarray, instance: np.ndarray, k: int, ring: int = 3) -> float:
    """|median clean grey of obstacle ``k``'s pixels - median of the background within ``ring`` px|."""
    import cv2

    m = (instance == k).astype(np.uint8)
    around = (cv2.dilate(m, np.ones((2 * ring + 1, 2 * ring + 1), np.uint8)) > 0) & (instance < 0)
    if not m.any() or not around.any():
        return 255.0
    c = clean.astype(np.float64)
    return float(abs(np.median(c[m > 0]) - np.median(c[around])))


def _scene_frames(job) -> tuple[list, ...]:
    import sim
    from perception.safety.denoise import HybridDenoiser
    from sim.obstacles import random_obstacles
    from sim.safety_world import SafetyWorld
    from sim.sensors.infrared import InfraredModel

    seed, frames = job[:2]
    kinds = job[2] if len(job) > 2 and job[2] is not None else KIND_NAMES
    lengths = job[3] if len(job) > 3 else None
    rng = np.random.default_rng(seed)
    width = float(rng.uniform(7.0, 10.0))
    n = int(rng.choice([0, 1, 2, 2, 3, 3, 4]))
    obstacles = random_obstacles(rng, n, (4.5, 15.5), width / 2, kinds=tuple(kinds))
    # the face at the far end: 20 m unless a range is given (drawn last: the default sets keep their seeds)
    length = 20.0 if lengths is None else float(np.random.default_rng(seed + 7).uniform(*lengths))
    scene = sim.load_scene({"seed": int(seed % 2**31), "tunnel": {"width": width, "length": length,
                                                                  "wall_height": float(rng.uniform(3.0, 4.5))},
                            "obstacles": [{"kind": o.kind, "position": list(o.position), "yaw": o.yaw}
                                          for o in obstacles]})
    ir = InfraredModel(ambient=float(rng.uniform(16, 26)), extinction=float(rng.uniform(0.01, 0.08)))
    den = HybridDenoiser.fast()
    world = None
    imgs, boxes, classes, kinds_out, contrast = [], [], [], [], []
    for f in range(frames):
        pose = (float(rng.uniform(0, 1)), float(rng.uniform(-0.8, 0.8)), 0.0, float(rng.uniform(-0.08, 0.08)))
        world = SafetyWorld(scene, infrared=ir, base_pose=pose, tunnel=None if world is None else world.tunnel)
        frame = world.frame(f, noise_std=float(rng.uniform(5, 20)))
        ir_img = frame.infrared
        imgs.append(den(ir_img.image))
        boxes.append(ir_img.boxes.astype(np.float32))
        classes.append(np.array([CLASSES.index(world.obstacles[k].label) for k in ir_img.box_obstacles], np.int64))
        kinds_out.append(np.array([KIND_NAMES.index(world.obstacles[k].kind) for k in ir_img.box_obstacles],
                                  np.int64))
        contrast.append(np.array([box_contrast(ir_img.clean, ir_img.instance, int(k))
                                  for k in ir_img.box_obstacles], np.float32))
    return imgs, boxes, classes, kinds_out, contrast


def render_ir_set(path: str | Path, scenes: int, frames: int, seed: int, workers: int = 2,
                  kinds: tuple[str, ...] | None = None, first_scene: int = 0,
                  lengths: tuple[float, float] | None = None) -> Path:
    """Render ``scenes`` x ``frames`` images into one ``.npz`` (images, boxes, classes, counts, kinds, contrast).

    Scene ``s`` has the seed ``seed * 100003 + s`` for s in ``first_scene .. first_scene + scenes - 1``,
    so a larger set of the same ``seed`` begins with the smaller one. ``kinds``: the obstacle kinds
    drawn (uniformly, repeats weight a kind; default all four once). ``lengths``: a (min, max)
    tunnel length [m] (where the face stands; default 20 m).
    """
    from concurrent.futures import ProcessPoolExecutor

    jobs = [(seed * 100003 + s, frames, kinds, lengths) for s in range(first_scene, first_scene + scenes)]
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            parts = list(ex.map(_scene_frames, jobs))
    else:
        parts = [_scene_frames(j) for j in jobs]
    cols = [[x for p in parts for x in p[i]] for i in range(5)]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    counts = np.array([len(b) for b in cols[1]])
    np.savez_compressed(path, images=np.stack(cols[0]), boxes=np.concatenate(cols[1]).reshape(-1, 4),
                        classes=np.concatenate(cols[2]).reshape(-1), counts=counts,
                        kinds=np.concatenate(cols[3]).reshape(-1), contrast=np.concatenate(cols[4]).reshape(-1))
    return path


def load_ir_set(path: str | Path) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Images (N, H, W) uint8, per image boxes (K, 4) [px] and classes (K,)."""
    z = np.load(path)
    cut = np.cumsum(z["counts"])[:-1]
    return z["images"], np.split(z["boxes"], cut), np.split(z["classes"], cut)


def load_ir_meta(path: str | Path) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
    """Per image the kinds (K,) (indices of ``KIND_NAMES``) and thermal contrasts (K,) [grey levels].

    None for a set written before they were stored.
    """
    z = np.load(path)
    if "contrast" not in z.files:
        return None
    cut = np.cumsum(z["counts"])[:-1]
    return np.split(z["kinds"], cut), np.split(z["contrast"], cut)


def concat_ir_sets(paths, out: str | Path) -> Path:
    """One ``.npz`` of several sets written by ``render_ir_set``, in order."""
    zs = [np.load(p) for p in paths]
    out = Path(out)
    np.savez_compressed(out, **{k: np.concatenate([z[k] for z in zs]) for k in zs[0].files})
    return out
