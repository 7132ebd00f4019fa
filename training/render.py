"""Detector data sets rendered by the simulator, with domain randomisation.

Each scene is drawn from a seeded generator: profile (arch, horseshoe, circle), span, wall
height, overbreak and roughness, arch spacing, flange width and depth, clutter (duct, pipe,
cables, lamps), camera FOV and distortion, headlight power (exposure), shot noise,
vignetting, dust and the rock texture (the scene seed). Each image of a scene comes from a
random camera pose looking at the wall or crown from 2 to 4.5 m, inclined along the tunnel
(seed 000's Table 2 condition), rolled so that the arches run across or along the image.

Conditions: ``train`` (inclination within +-35 deg, dust 0..0.7 half of the time),
``frontal`` (within +-8 deg, no dust), ``inclined_dusty`` (20..35 deg, dust 0.3..0.7).
Seeds: every image's randomness follows from ``(seed, scene index)``; training and test
sets are rendered with disjoint seeds (training/train.py fixes them).

Labels: one box per arch around its visible pixels (``arch_boxes``), leaving out specks:
where the lens distortion of a wide, strongly barrelled camera folds back in the image
corners, a few scattered pixels there hit arches that are elsewhere or out of view, and the
simulator's own boxes (every pixel counts) then span the whole image.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["CONDITIONS", "arch_boxes", "random_camera_pose", "random_scene", "render_set"]

CONDITIONS = {
    "train": {"incline_deg": (-35.0, 35.0), "dust": (0.0, 0.7), "dust_prob": 0.5},
    "frontal": {"incline_deg": (-8.0, 8.0), "dust": (0.0, 0.0), "dust_prob": 0.0},
    "inclined_dusty": {"incline_deg": (20.0, 35.0), "dust": (0.3, 0.7), "dust_prob": 1.0},
}


def random_scene(rng: np.random.Generator, seed: int, condition: str = "train"):
    """A validated ``sim.scene.Scene`` with randomised geometry, clutter and camera."""
    from sim.scene import Scene

    cond = CONDITIONS[condition]
    profile = str(rng.choice(["arch", "arch", "horseshoe", "circle"]))
    width = float(rng.uniform(7.0, 11.0))
    if profile == "circle":
        wall = float(rng.uniform(1.0, width / 2 - 0.7))
    elif profile == "horseshoe":
        wall = float(rng.uniform(2.5, min(4.5, width - 0.6)))
    else:
        wall = float(rng.uniform(2.5, 4.5))
    spacing = float(rng.uniform(0.6, 1.6))
    flange = float(rng.uniform(0.10, min(0.30, spacing - 0.25)))
    count = 7
    first = 5.0
    dust = float(rng.uniform(*cond["dust"])) if rng.uniform() < cond["dust_prob"] else 0.0
    changes = {
        "seed": int(seed),
        "tunnel.profile": profile, "tunnel.width": width, "tunnel.wall_height": wall,
        "tunnel.length": first + (count - 1) * spacing + 5.0,
        "tunnel.overbreak": float(rng.uniform(0.03, 0.25)),
        "tunnel.roughness": float(rng.uniform(0.005, 0.04)),
        "arches.first_x": first, "arches.spacing": spacing, "arches.count": count,
        "arches.flange_width": flange, "arches.depth": float(rng.uniform(0.10, 0.25)),
        "sensors.dust": dust,
        "sensors.camera.hfov_deg": float(rng.uniform(60.0, 80.0)),
        "sensors.camera.dist": [float(rng.uniform(-0.2, 0.0)), float(rng.uniform(0.0, 0.05)), 0.0, 0.0, 0.0],
        "sensors.camera.light": float(rng.uniform(0.4, 2.5)),
        "sensors.camera.noise": float(rng.uniform(0.005, 0.05)),
        "sensors.camera.vignetting": float(rng.uniform(0.0, 0.5)),
        "clutter.duct": bool(rng.uniform() < 0.3), "clutter.pipe": bool(rng.uniform() < 0.3),
        "clutter.cables": bool(rng.uniform() < 0.3), "clutter.lamps": bool(rng.uniform() < 0.3),
        "calibration.boards": 0,
    }
    return Scene().replace(**changes)


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(axis, float) / np.linalg.norm(axis) * angle).as_matrix()


def random_camera_pose(scene, rng: np.random.Generator, condition: str = "train") -> np.ndarray:
    """``T_world_camera`` looking at the profile between the first and last arch."""
    from sim.profile import Profile

    tc = scene.tunnel
    prof = Profile(tc.profile, tc.width, tc.wall_height)
    xs = scene.arch_x
    x = float(rng.uniform(xs[1], xs[-2]))
    yz, nrm = prof.evaluate(np.array([rng.uniform(0.08, 0.92) * prof.length]))
    n = np.r_[0.0, nrm[0]]  # inward normal
    wall = np.r_[x, yz[0]]
    tangent = np.cross(n, [1.0, 0.0, 0.0])  # along the profile
    lo, hi = CONDITIONS[condition]["incline_deg"]
    incline = np.radians(rng.uniform(lo, hi)) * (rng.choice([-1, 1]) if lo >= 0 else 1)
    d = _rot(tangent, incline) @ _rot([1.0, 0, 0], np.radians(rng.uniform(-10, 10))) @ -n
    standoff = float(rng.uniform(2.0, 4.5))
    origin = wall - d * standoff
    y = np.array([1.0, 0, 0]) - d * d[0]
    y /= np.linalg.norm(y)
    R = np.c_[np.cross(y, d), y, d]
    roll = np.radians(rng.uniform(-10, 10)) + (np.pi / 2 if rng.uniform() < 0.5 else 0.0)
    R = R @ _rot([0, 0, 1.0], roll)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, origin
    return T


def arch_boxes(instance: np.ndarray, min_pixels: int = 20, min_share: float = 0.02) -> np.ndarray:
    """(K, 4) [x1, y1, x2, y2] boxes [pixel edges] of the arches in an (H, W) instance map (-1: none).

    Per arch, its 8-connected pieces of at least ``min_pixels`` and at least ``min_share`` of
    its largest piece (a pipe or cable in front splits an arch into large pieces; the corner
    specks are a few pixels each); an arch with no such piece has no box.
    """
    import cv2

    boxes = []
    for k in np.unique(instance[instance >= 0]):
        n, _, stats, _ = cv2.connectedComponentsWithStats((instance == k).astype(np.uint8), connectivity=8)
        area = stats[1:, cv2.CC_STAT_AREA]
        keep = stats[1:][(area >= min_pixels) & (area >= min_share * area.max(initial=0))]
        if not len(keep):
            continue
        x, y = keep[:, cv2.CC_STAT_LEFT], keep[:, cv2.CC_STAT_TOP]
        boxes.append([x.min(), y.min(), (x + keep[:, cv2.CC_STAT_WIDTH]).max(),
                      (y + keep[:, cv2.CC_STAT_HEIGHT]).max()])
    return np.array(boxes, float).reshape(-1, 4)


def _render_scene(job) -> list[tuple[str, np.ndarray, np.ndarray]]:
    from sim.world import SimWorld

    seed, index, per_scene, condition, robot = job
    rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
    scene = random_scene(rng, (seed * 100003 + index) % 2**32, condition)
    world = SimWorld(scene, robot=robot)
    out = []
    for k in range(per_scene):
        img = world.image_at(random_camera_pose(scene, rng, condition), capture=k)
        out.append((f"{seed}_{index:04d}_{k:02d}", img.image, arch_boxes(img.instance)))
    return out


def render_set(folder: str | Path, images: int, seed: int, condition: str = "train",
               per_scene: int = 6, workers: int = 1, progress=None) -> Path:
    """Render ``images`` labelled images (YOLO TXT, class 0 = arch) into ``folder``."""
    from kinematics.robot import load_robot
    from training.datasets import write_yolo

    if condition not in CONDITIONS:
        raise BadInput("condition", f"{condition!r}; expected one of {', '.join(CONDITIONS)}")
    folder = Path(folder)
    robot = load_robot() if workers <= 1 else None
    n_scenes = -(-images // per_scene)
    jobs = [(seed, i, min(per_scene, images - i * per_scene), condition, robot) for i in range(n_scenes)]
    wrap = progress or (lambda it, total, label: it)
    if workers > 1:
        from multiprocessing import get_context

        with get_context("spawn").Pool(workers) as pool:
            results = wrap(pool.imap(_render_scene, jobs), len(jobs), f"render {condition}")
            for res in results:
                for name, img, boxes in res:
                    write_yolo(folder, name, img, boxes)
    else:
        for job in wrap(jobs, len(jobs), f"render {condition}"):
            for name, img, boxes in _render_scene(job):
                write_yolo(folder, name, img, boxes)
    return folder
