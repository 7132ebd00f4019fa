"""A pinhole camera with OpenCV distortion, rendered by ray casting with a headlight."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from kinematics.errors import BadInput
from sim.materials import ALBEDO_RGB, TEXTURE

__all__ = ["CameraImage", "CameraModel"]

D_REF = 3.0  # [m] distance at which light = 1 gives albedo-proportional mid-tones
GLARE = 0.3  # veiling glare of the headlight scattered by dust, at full depth (0..1 of white)


@dataclass(frozen=True)
class CameraImage:
    """One rendered image with ground truth.

    image: (H, W) or (H, W, 3) uint8 (RGB order); material: (H, W) uint8 ``Material`` per
    pixel (NONE = 255: nothing hit); instance: (H, W) int16 arch index or -1; boxes: (K, 4)
    float [x1, y1, x2, y2] px, pixel edges (pixel (r, c) covers x in [c, c+1)), one per
    visible arch; box_arches: (K,) arch index of each box; depth: (H, W) ray distance [m]
    (inf: nothing); T_world_camera: 4x4 pose of ``camera_optical`` [m].
    """

    image: np.ndarray
    material: np.ndarray
    instance: np.ndarray
    boxes: np.ndarray
    box_arches: np.ndarray
    depth: np.ndarray
    T_world_camera: np.ndarray

    def validate(self) -> None:
        """Masks of the image's size, one arch per box, boxes inside the image; ``BadInput``."""
        H, W = self.material.shape
        if self.image.shape[:2] != (H, W) or self.instance.shape != (H, W) or self.depth.shape != (H, W):
            raise BadInput("CameraImage", f"image {self.image.shape}, instance {self.instance.shape} and "
                           f"depth {self.depth.shape} must match the mask {(H, W)}")
        b = np.asarray(self.boxes).reshape(-1, 4)
        if len(b) != len(self.box_arches):
            raise BadInput("CameraImage", f"{len(b)} boxes but {len(self.box_arches)} box_arches")
        if len(b) and (b[:, 0].min() < 0 or b[:, 1].min() < 0 or b[:, 2].max() > W or b[:, 3].max() > H
                       or np.any(b[:, 2] <= b[:, 0]) or np.any(b[:, 3] <= b[:, 1])):
            raise BadInput("CameraImage", f"boxes must lie in the {W}x{H} image with x1 < x2, y1 < y2")


class CameraModel:
    """Intrinsics and rendering of a ``CameraConfig``.

    ``K`` (3, 3), ``dist`` (5,) = [k1, k2, p1, p2, k3] as OpenCV; pixel centres at integer
    coordinates (OpenCV's convention).
    """

    def __init__(self, cfg, min_box_pixels: int = 20) -> None:
        self.cfg = cfg
        self.width, self.height = int(cfg.width), int(cfg.height)
        f = self.width / 2 / np.tan(np.radians(cfg.hfov_deg) / 2)
        cx = (self.width - 1) / 2 + cfg.principal_offset[0]
        cy = (self.height - 1) / 2 + cfg.principal_offset[1]
        self.K = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
        self.dist = np.array(cfg.dist, float)
        self.min_box_pixels = min_box_pixels
        self._rays: np.ndarray | None = None
        self._rays_t: np.ndarray | None = None
        self._vignette: np.ndarray | None = None

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Normalised undistorted (N, 2) -> distorted image-plane coordinates (OpenCV model)."""
        k1, k2, p1, p2, k3 = self.dist
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.c_[xd, yd]

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of points (N, 3) in ``camera_optical`` [m] (z > 0), as cv2.projectPoints."""
        p = np.asarray(points_camera, float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise BadInput("points_camera", f"expected shape (N, 3), got {p.shape}")
        xy = p[:, :2] / p[:, 2:3]
        d = self.distort(xy)
        return d @ self.K[:2, :2].T + self.K[:2, 2]

    def undistort(self, uv: np.ndarray, iterations: int = 40) -> np.ndarray:
        """Normalised undistorted coordinates (N, 2) of pixels (N, 2).

        Fixed-point iteration then Newton steps, to about 1e-12.
        """
        K = self.K
        target = (np.asarray(uv, float) - K[:2, 2]) / np.diag(K)[:2]
        xy = target.copy()
        k1, k2, p1, p2, k3 = self.dist
        for _ in range(iterations):
            x, y = xy[:, 0], xy[:, 1]
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            xy = np.c_[(target[:, 0] - dx) / radial, (target[:, 1] - dy) / radial]
        eps = 1e-7
        for _ in range(3):  # Newton with a finite-difference Jacobian
            f = self.distort(xy) - target
            jx = (self.distort(xy + [eps, 0]) - self.distort(xy - [eps, 0])) / (2 * eps)
            jy = (self.distort(xy + [0, eps]) - self.distort(xy - [0, eps])) / (2 * eps)
            det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
            xy = xy - np.c_[(jy[:, 1] * f[:, 0] - jy[:, 0] * f[:, 1]) / det,
                            (-jx[:, 1] * f[:, 0] + jx[:, 0] * f[:, 1]) / det]
        return xy

    def pixel_rays(self) -> np.ndarray:
        """(H * W, 3) unit rays in ``camera_optical`` through every pixel centre, row-major."""
        if self._rays is None:
            v, u = np.mgrid[0:self.height, 0:self.width]
            xy = self.undistort(np.c_[u.ravel(), v.ravel()].astype(float))
            d = np.c_[xy, np.ones(len(xy))]
            self._rays = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
            self._rays_t = np.ascontiguousarray(self._rays.T)
            cos = self._rays[:, 2]
            self._vignette = (1 - self.cfg.vignetting * (1 - cos ** 4) / max(1 - cos.min() ** 4, 1e-9)
                              ).astype(np.float32)
        return self._rays

    def render(self, raycaster, T_world_camera: np.ndarray, rng: np.random.Generator,
               dust: float = 0.0, boards=(), texture_seed: int = 0) -> CameraImage:
        """Render one image from pose ``T_world_camera`` (headlight at ``light_offset``)."""
        cfg = self.cfg
        T = np.asarray(T_world_camera, float)
        self.pixel_rays()
        d3 = T[:3, :3].astype(np.float32) @ self._rays_t  # (3, N) world ray directions
        o = T[:3, 3]
        hits = raycaster.cast(o, d3.T, boards)
        H, W = self.height, self.width
        t = hits.t
        hit = np.isfinite(t)
        # dense over all pixels, components as rows (gathers and (N, 3) reductions cost more
        # than the few misses): misses get t = 0, material NONE (255, zero albedo)
        th = np.where(hit, t, np.float32(0.0))
        p3 = d3 * th
        p3 += o.astype(np.float32)[:, None]
        lv = (o + T[:3, :3] @ np.asarray(cfg.light_offset, float)).astype(np.float32)[:, None] - p3
        dl2 = lv[0] * lv[0] + lv[1] * lv[1] + lv[2] * lv[2]
        np.maximum(dl2, np.float32(1e-6), out=dl2)
        dl = np.sqrt(dl2)
        n3 = hits.normal.T
        cos_i = (n3[0] * lv[0] + n3[1] * lv[1] + n3[2] * lv[2]) / dl
        np.maximum(cos_i, np.float32(0.0), out=cos_i)
        mat = hits.material
        tex = _TEXTURE_256[mat] * _texture(p3, texture_seed)
        tex += np.float32(1.0)
        irr = np.float32(cfg.light * D_REF ** 2) * cos_i / dl2 * tex + np.float32(0.02)
        beta = np.float32(0.25 * dust)  # [1/m] extinction of the dust cloud (dust 1: 12 m visibility)
        glare = np.float32(GLARE * cfg.light)
        if beta > 0:
            irr *= np.exp(-beta * (th + dl))
            air = np.where(hit, glare * (1 - np.exp(-beta * th)), glare)
        else:
            air = None
        channels = 3 if cfg.rgb else 1
        if len(boards) and np.any(hits.board >= 0):
            albedo = (_ALBEDO_256[mat] if cfg.rgb else _GREY_256[mat][:, None]).copy()
            white = np.zeros(len(t), bool)
            for k, b in enumerate(boards):
                m = hits.board == k
                white[m] = b.is_white(hits.board_uv[m])
            on = hits.board >= 0
            albedo[on] = np.where(white[on, None], np.float32(0.85), np.float32(0.04))
            val = albedo * irr[:, None]
        elif cfg.rgb:
            val = _ALBEDO_256[mat] * irr[:, None]
        else:
            val = (_GREY_256[mat] * irr)[:, None]
        if air is not None:
            val += air[:, None]
        val *= self._vignette[:, None]
        # gamma 1/2.2 and shot noise (std noise * sqrt(level)) through 4096-level tables
        q = np.clip(val * np.float32(4095.0), 0, 4095).astype(np.int16)
        level = _GAMMA[q]
        if cfg.noise > 0:
            level += np.float32(cfg.noise * 255.0) * _SQRT_GAMMA[q] \
                * rng.standard_normal(level.shape, dtype=np.float32)
        img = np.clip(level + np.float32(0.5), 0, 255).astype(np.uint8)
        img = img.reshape(H, W, channels) if channels == 3 else img.reshape(H, W)
        material = hits.material.reshape(H, W)
        instance = hits.instance.reshape(H, W)
        boxes, owners = _boxes(instance, self.min_box_pixels)
        depth = t.reshape(H, W)
        return CameraImage(img, material, instance, boxes, owners, depth, T)


_ALBEDO_256 = np.zeros((256, 3), np.float32)  # indexed by material, NONE (255) -> 0
_ALBEDO_256[: len(ALBEDO_RGB)] = ALBEDO_RGB
_GREY_256 = _ALBEDO_256.mean(axis=1)
_TEXTURE_256 = np.zeros(256, np.float32)
_TEXTURE_256[: len(TEXTURE)] = TEXTURE
_GAMMA = (np.linspace(0.0, 1.0, 4096) ** (1 / 2.2) * 255.0).astype(np.float32)
_SQRT_GAMMA = np.sqrt(_GAMMA / 255.0).astype(np.float32)
TEXEL = 0.012  # [m] texture map resolution; the map repeats every 1024 texels (12.3 m)


@lru_cache(maxsize=8)
def _texture_map(seed: int) -> np.ndarray:
    """A 1024 x 1024 tileable noise map in about [-1, 1], fixed by ``seed``.

    Octaves of smoothed white noise (3 cm to 1 m).
    """
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    out = np.zeros((1024, 1024))
    for sigma, w in ((1.0, 0.2), (3.0, 0.25), (8.0, 0.25), (25.0, 0.2), (70.0, 0.1)):
        f = gaussian_filter(rng.standard_normal((1024, 1024)), sigma, mode="wrap")
        out += w * f / f.std()
    return (out / (3 * out.std())).astype(np.float32)


def _texture(p3: np.ndarray, seed: int) -> np.ndarray:
    """Procedural texture in about [-1, 1] at world points given as rows (3, N).

    The noise map laid along x and along y + z (so walls and crown both carry it).
    """
    tex = _texture_map(seed)
    inv = np.float32(1.0 / TEXEL)
    u = (p3[0] * inv).astype(np.int32) & 1023
    v = ((p3[1] + p3[2]) * inv).astype(np.int32) & 1023
    return tex[v, u]


def _boxes(instance: np.ndarray, min_pixels: int) -> tuple[np.ndarray, np.ndarray]:
    flat = instance.ravel()
    idx = np.flatnonzero(flat >= 0)
    if not len(idx):
        return np.zeros((0, 4)), np.zeros(0, np.int64)
    W = instance.shape[1]
    ks = flat[idx]
    rows, cols = idx // W, idx % W
    boxes, owners = [], []
    for k in np.unique(ks):
        m = ks == k
        if m.sum() < min_pixels:
            continue
        r, c = rows[m], cols[m]
        boxes.append([c.min(), r.min(), c.max() + 1, r.max() + 1])
        owners.append(int(k))
    return np.array(boxes, float).reshape(-1, 4), np.array(owners, np.int64)


