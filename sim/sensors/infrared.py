"""A thermal (long-wave infrared) camera: per-material temperature, low contrast, Gaussian noise.

Seed 001 watches the work zone with an infrared camera because dust and spray mist blind a
visible one. Each ray's first hit gives a surface temperature (``TUNNEL_TEMPERATURE`` per
material, the obstacle's own for people, boards, bottles and machines), the air between
pulls it toward ``ambient`` (transmission ``exp(-extinction * d)``), a linear map takes
``[t_min, t_max]`` deg C to 0..255 (a wide span: the low contrast of real thermal video), a
slight optical blur softens edges and Gaussian noise of std ``noise_std`` (seed: 10 and 20 on
8-bit) is added. The clean image is kept as truth for the denoising benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["InfraredImage", "InfraredModel", "TUNNEL_TEMPERATURE", "ir_intrinsics"]

# deg C per sim.Material: rock, floor, arch, face, shotcrete (hydration heat), duct, pipe (cold
# water), cable, lamp, board
TUNNEL_TEMPERATURE = np.array([22.0, 20.5, 21.0, 23.0, 28.0, 22.5, 17.0, 23.0, 42.0, 22.0])


def ir_intrinsics(width: int = 384, height: int = 288, hfov_deg: float = 50.0) -> np.ndarray:
    """Pinhole K (3, 3) of the infrared camera (no distortion), principal point at the centre."""
    f = width / 2 / np.tan(np.radians(hfov_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])


@dataclass(frozen=True)
class InfraredImage:
    """One thermal frame with truth.

    image: (H, W) uint8 with noise; clean: (H, W) uint8 without noise; temperature: (H, W)
    float32 apparent temperature [deg C]; instance: (H, W) int16 obstacle index or -1; boxes:
    (K, 4) [x1, y1, x2, y2] px (pixel edges) of the visible obstacles; box_obstacles: (K,)
    their indices; depth: (H, W) ray length [m] (inf: nothing); T_world_camera: 4x4 pose of the
    camera's optical frame (z forward, x right, y down).
    """

    image: np.ndarray
    clean: np.ndarray
    temperature: np.ndarray
    instance: np.ndarray
    boxes: np.ndarray
    box_obstacles: np.ndarray
    depth: np.ndarray
    T_world_camera: np.ndarray

    def validate(self) -> None:
        """Arrays of one size, boxes inside the image; ``BadInput`` otherwise."""
        H, W = self.image.shape
        for name in ("clean", "temperature", "instance", "depth"):
            if getattr(self, name).shape != (H, W):
                raise BadInput("InfraredImage", f"{name} {getattr(self, name).shape} must be {(H, W)}")
        b = np.asarray(self.boxes).reshape(-1, 4)
        if len(b) != len(self.box_obstacles):
            raise BadInput("InfraredImage", f"{len(b)} boxes but {len(self.box_obstacles)} box_obstacles")
        if len(b) and (b[:, :2].min() < 0 or b[:, 2].max() > W or b[:, 3].max() > H
                       or np.any(b[:, 2:] <= b[:, :2])):
            raise BadInput("InfraredImage", f"boxes must lie in the {W}x{H} image with x1 < x2, y1 < y2")


class InfraredModel:
    """Intrinsics and thermal rendering.

    Args:
        width, height: [px] (seed: 384 x 288); hfov_deg: horizontal field of view [deg].
        noise_std: Gaussian noise std on the 8-bit image; ambient: air temperature [deg C];
        span: (t_min, t_max) [deg C] mapped to 0..255; extinction: mist/dust [1/m];
        blur: optical blur std [px]; min_box_pixels: visible pixels for a truth box.

    """

    def __init__(self, width: int = 384, height: int = 288, hfov_deg: float = 50.0, noise_std: float = 10.0,
                 ambient: float = 21.0, span: tuple[float, float] = (5.0, 65.0), extinction: float = 0.03,
                 blur: float = 0.7, min_box_pixels: int = 30) -> None:
        if not (8 <= width <= 4096 and 8 <= height <= 4096 and 5 < hfov_deg < 170 and noise_std >= 0
                and span[0] < span[1] and extinction >= 0):
            raise BadInput("InfraredModel", f"need 8..4096 px, 5 < hfov_deg < 170, noise_std >= 0, "
                           f"t_min < t_max, extinction >= 0; got {width}x{height}, {hfov_deg}, {noise_std}, "
                           f"{span}, {extinction}")
        self.width, self.height = int(width), int(height)
        self.K = ir_intrinsics(self.width, self.height, hfov_deg)
        self.noise_std, self.ambient, self.span = float(noise_std), float(ambient), tuple(span)
        self.extinction, self.blur, self.min_box_pixels = float(extinction), float(blur), min_box_pixels
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        d = np.c_[(u.ravel() - self.K[0, 2]) / self.K[0, 0], (v.ravel() - self.K[1, 2]) / self.K[1, 1],
                  np.ones(u.size)]
        self.rays_camera = d / np.linalg.norm(d, axis=1, keepdims=True)

    def render(self, caster, T_world_camera: np.ndarray, rng: np.random.Generator, temperatures: np.ndarray,
               obstacle_base: int, noise_std: float | None = None) -> InfraredImage:
        """The frame seen from ``T_world_camera``.

        ``caster`` is a ``sim.raycast.Raycaster`` over the tunnel plus obstacle triangles;
        obstacle hits carry instance ``obstacle_base + k``; ``temperatures`` (n_obstacles,) [deg C].
        """
        import cv2

        H, W = self.height, self.width
        R, o = T_world_camera[:3, :3], T_world_camera[:3, 3]
        d = self.rays_camera @ R.T
        hits = caster.cast(o, d)
        t = hits.t
        mat = hits.material.astype(np.int64)
        inst = hits.instance.astype(np.int64)
        obst = np.where(inst >= obstacle_base, inst - obstacle_base, -1)
        temp = np.full(len(t), self.ambient)
        tunnel = (obst < 0) & (mat < len(TUNNEL_TEMPERATURE))
        temp[tunnel] = TUNNEL_TEMPERATURE[mat[tunnel]]
        p = o + d * np.where(np.isfinite(t), t, 0.0)[:, None]
        # slow temperature field on the rock (seepage, ventilation): +-1.5 deg C
        temp[tunnel] += 1.5 * np.sin(0.9 * p[tunnel, 0] + 0.4 * p[tunnel, 2]) * np.cos(0.7 * p[tunnel, 1])
        ob = obst >= 0
        if ob.any():
            temp[ob] = np.asarray(temperatures, float)[obst[ob]]
            # warmer top (head, engine deck) and cooler base
            temp[ob] += 2.0 * (p[ob, 2] - 0.8)
        tau = np.exp(-self.extinction * np.where(np.isfinite(t), t, 50.0))
        temp = temp * tau + self.ambient * (1 - tau)
        temp = temp.reshape(H, W).astype(np.float32)
        lo, hi = self.span
        grey = (temp - lo) * (255.0 / (hi - lo))
        if self.blur > 0:
            grey = cv2.GaussianBlur(grey, (0, 0), self.blur)
        clean = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
        std = self.noise_std if noise_std is None else float(noise_std)
        noisy = np.clip(np.rint(grey + rng.normal(0.0, std, grey.shape)), 0, 255).astype(np.uint8)
        obst = obst.reshape(H, W).astype(np.int16)
        boxes, which = [], []
        for k in np.unique(obst[obst >= 0]):
            rr, cc = np.nonzero(obst == k)
            if len(rr) >= self.min_box_pixels:
                boxes.append([cc.min(), rr.min(), cc.max() + 1, rr.max() + 1])
                which.append(int(k))
        img = InfraredImage(noisy, clean, temp, obst, np.array(boxes, float).reshape(-1, 4),
                            np.array(which, np.int64), t.reshape(H, W).astype(np.float32),
                            np.array(T_world_camera, float))
        img.validate()
        return img
