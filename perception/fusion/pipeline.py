"""One capture (a scan and an image) to bay observations (seed 000, III.B.2-3).

Stages, each timed: ``detect`` (the arch detector, or boxes given), ``lines`` (each box refined
to the arch's two edges, perception.lines), ``project`` (the scan into the image), ``select``
(points between the facing edges of adjacent arches), ``cluster`` (Kd-tree Euclidean
clustering, d_th), ``normals``, ``planes`` (the arch planes) and ``transform`` (into the frame
given, ``base_link`` through the boom's FK).
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import BadInput
from perception.camera import Calibration
from perception.fusion.arch_plane import ArchPlane, arch_scatter, common_normal, fit_arch_plane, flange_plane
from perception.fusion.clustering import euclidean_clusters
from perception.fusion.projection import Projection, project_cloud
from perception.fusion.scan3d import ScanConfig, pca_normals, scan_arches, voxel_grid
from perception.lines import ArchEdges, LineConfig, box_edges, refine_box

__all__ = ["BayObservation", "CaptureResult", "FusionConfig", "perceive_capture", "reselect_capture"]


@dataclass(frozen=True)
class FusionConfig:
    """Parameters of fusion and clustering, with their defaults.

    d_th: the seed's clustering radius threshold [m]: points closer than this are one cluster.
        0.3 m joins the VLP-16's rings (2 deg apart: 0.1 m at 3 m, 0.28 m at 8 m) and parts
        bodies standing clear of the rock (pipes, ducts: >= 0.2 m inside the arches + gap).
    min_cluster_share: clusters with at least this share of the largest cluster's points are
        kept with it (a bay cut in two by an occlusion shadow).
    same_arch_overlap: boxes whose extents across the arch overlap by this share of the
        narrower are pieces of one arch and are joined.
    extend_px: a bay reaches this far [px] along the arch beyond the end of one of its two
        arches' boxes (a detector's box may stop short of the image border).
    min_bay_points: fewer found points than this: no bay.
    voxel: output point spacing [m] (points and normals averaged per voxel).
    normal_k: neighbours of the PCA normal of each output point (16 voxels of 5 cm span the
        VLP-16's neighbouring rings).
    max_step: output points standing farther than this [m] out of their neighbours' surface
        are dropped (slivers of flange or web at a bay's edges, which tilt the planner's and
        verifier's local planes).
    min_depth: points closer than this in front of the camera count as behind it [m].
    edge_step_px: sample spacing along an arch's edges for its plane [px].
    depth_radius_px: LiDAR points within this many pixels give an edge sample its depth.
    flange_margin_px: an arch's LiDAR hits are searched this far beyond its image edges [px].
    min_flange_hits: fewer hits on an arch's flange than this (a ring grazing it): its plane
        comes from its image edges at the rock's depth instead.
    max_flange_height: flange hits lie within this distance [m] of the bay's rock points.
    flange_band: flange hits stand within this much [m] of the arch's outermost hits (the
        95th percentile of height above the rock; the web and outer flange lie lower).
    refine_lines: False: the detector's boxes are the arches' edges (the seed's "without LSD").
    lines: the line refinement's parameters.
    refine_scan: True (ours): the arch planes refined in the whole scan, the next arch one
        spacing beyond found there, and each bay's points selected in 3-D between the planes over
        the whole profile the rings cover (perception.fusion.scan3d); False: the seed's
        selection in the image only.
    scan: parameters of that refinement.
    max_up: bay points whose normal faces up (cosine to the frame's z above this) are the
        floor, not rock, and are dropped (frame z up: ``base_link``; only with ``refine_scan``).
    reselect: several captures (``perceive_folder``): once their arch planes are merged, each
        capture's bays are selected again in its scan between the merged planes
        (``reselect_capture``), and the areas are built from those.
    """

    d_th: float = 0.3
    min_cluster_share: float = 0.2
    same_arch_overlap: float = 0.6
    extend_px: float = 100.0
    min_bay_points: int = 30
    voxel: float = 0.05
    normal_k: int = 16
    max_step: float = 0.04
    min_depth: float = 0.1
    edge_step_px: float = 8.0
    depth_radius_px: float = 25.0
    flange_margin_px: float = 6.0
    min_flange_hits: int = 40
    max_flange_height: float = 0.4
    flange_band: float = 0.05
    refine_lines: bool = True
    lines: LineConfig = field(default_factory=LineConfig)
    refine_scan: bool = True
    scan: ScanConfig = field(default_factory=ScanConfig)
    max_up: float = 0.8
    reselect: bool = True

    def validate(self) -> FusionConfig:
        """Raise ``BadInput`` unless every value is in range; returns self."""
        for name in ("d_th", "voxel", "edge_step_px", "depth_radius_px"):
            if not getattr(self, name) > 0:
                raise BadInput("fusion config", f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.min_cluster_share <= 1:
            raise BadInput("fusion config", f"min_cluster_share must be in [0, 1], got {self.min_cluster_share}")
        if self.min_bay_points < 3 or self.normal_k < 3:
            raise BadInput("fusion config", "min_bay_points and normal_k must be >= 3")
        return self


@dataclass(frozen=True)
class BayObservation:
    """The points between two adjacent arches of one image.

    left, right: the arches' indices in ``CaptureResult.arches`` (image order); points,
    normals: (N, 3) voxel-averaged surface points [m] and unit normals toward the sensor, in
    the result's frame; raw_index: indices into the scan of the points found; candidates: the
    points between the edges before clustering; score in [0, 1].
    """

    left: int
    right: int
    points: np.ndarray
    normals: np.ndarray
    raw_index: np.ndarray
    candidates: int
    score: float


@dataclass(frozen=True)
class CaptureResult:
    """What one capture gave.

    Arches in image order, their planes (None where not estimated), bays, the projection,
    per-stage wall-clock times [s], when no bay was found the reason, notes, and per-stage CPU
    times [s] of the process (all its threads; less sensitive than wall time to other jobs).
    """

    frame: str
    arches: list[ArchEdges]
    planes: list[ArchPlane | None]
    bays: list[BayObservation]
    projection: Projection | None
    times: dict[str, float]
    reason: str | None = None
    notes: list[str] = field(default_factory=list)
    cpu_times: dict[str, float] = field(default_factory=dict)


class _Clock:
    """Per-stage wall and CPU times: ``lap(name)`` closes the stage begun at the previous lap."""

    def __init__(self):
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.start()

    def start(self) -> None:
        self._t, self._c = time.perf_counter(), time.process_time()

    def lap(self, name: str) -> None:
        t, c = time.perf_counter(), time.process_time()
        self.wall[name] = t - self._t
        self.cpu[name] = c - self._c
        self._t, self._c = t, c


def _merge_boxes(boxes: np.ndarray, scores: np.ndarray, horizontal: bool,
                 min_overlap: float) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of one arch (a detector splits a long arch into pieces) joined into one.

    Two boxes are one arch where their extents across the arch overlap by at least
    ``min_overlap`` of the narrower; neighbouring arches, even curved ones, overlap far less.
    """
    c0, c1 = (1, 3) if horizontal else (0, 2)
    out = [[b.copy(), float(s)] for b, s in zip(boxes, scores, strict=True)]
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = out[i][0], out[j][0]
                inter = min(a[c1], b[c1]) - max(a[c0], b[c0])
                if inter >= min_overlap * min(a[c1] - a[c0], b[c1] - b[c0]):
                    out[i] = [np.r_[np.minimum(a[:2], b[:2]), np.maximum(a[2:], b[2:])], max(out[i][1], out[j][1])]
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return np.array([o[0] for o in out]).reshape(-1, 4), np.array([o[1] for o in out])


def _voxels(P: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(voxel index per point, centroids, counts) of cubic voxels of edge ``size`` [m]."""
    g = np.floor(P / size).astype(np.int64)
    g -= g.min(axis=0)
    dims = g.max(axis=0) + 1
    key = (g[:, 0] * dims[1] + g[:, 1]) * dims[2] + g[:, 2]
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    cent = np.stack([np.bincount(inv, weights=P[:, j]) for j in range(3)], axis=1) / counts[:, None]
    return inv, cent, counts


def main_clusters(P: np.ndarray, d_th: float, min_share: float) -> tuple[np.ndarray, int]:
    """Which of the points (N, 3) lie in the seed's clusters (``d_th``) of at least ``min_share`` of the largest.

    Returns the mask and the largest cluster's size. Clustered as the centroids of d_th / 3
    voxels (each weighted by its points): the seed's clusters up to a third of d_th at the ends
    of a gap, with a tenth of the neighbour pairs of the points themselves.
    """
    if len(P) == 0:
        return np.zeros(0, bool), 0
    inv_c, cent_c, counts_c = _voxels(P, d_th / 3)
    labels = euclidean_clusters(cent_c, d_th)
    sizes = np.bincount(labels, weights=counts_c)
    return (sizes[labels] >= min_share * sizes.max())[inv_c], int(sizes.max())


def _estimate_normals(points: np.ndarray, k: int, towards: np.ndarray,
                      coarse: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """PCA normals, and each point's step out of its neighbours' surface.

    The normal of a point is that of its ``coarse`` [m] voxel: PCA of the k nearest coarse
    voxel centroids (one small Kd-tree, closed-form eigenvectors), flipped toward ``towards``
    (the sensor); the step is the distance [m] of the point from the plane through those
    neighbours' mean. A 5 cm voxel grid queried for its 16 nearest took ten times as long for
    the same normals to a degree (the rings, 10-28 cm apart, set the scale either way).
    """
    inv, C, _ = voxel_grid(points, coarse)
    kk = min(k, len(C))
    if kk < 3:
        inv, C, kk = np.arange(len(points)), points, min(k, len(points))
    n, idx = pca_normals(C, kk, towards=towards, return_index=True)
    mu = C[idx].mean(axis=1)
    flip = np.einsum("ij,ij->i", towards - points, n[inv]) < 0  # per point: a coarse voxel may straddle
    n_p = n[inv] * np.where(flip, -1.0, 1.0)[:, None]
    step = np.abs(np.einsum("ij,ij->i", points - mu[inv], n_p))
    return n_p, step


def _edge_points(edges: ArchEdges, which: int, cfg: FusionConfig, calib: Calibration,
                 depth_a: np.ndarray, depth_z: np.ndarray) -> np.ndarray:
    """3-D points (K, 3) in ``lidar`` along one edge (0: lo, 1: hi).

    Depth (camera z) at an edge sample: the rock hits beside the arch, binned by their
    position a along the arch (mean per ``edge_step_px`` bin) and interpolated linearly in
    a; the rings cross an arch at a few places only. Samples farther than
    ``depth_radius_px`` beyond the outermost hit are left out.
    """
    a0, a1 = edges.a_range
    a = np.arange(a0 + cfg.edge_step_px / 2, a1, cfg.edge_step_px)
    c = edges.bounds(a)[which]
    uv = edges.to_image(a, c)
    cam = calib.camera
    ok = (uv[:, 0] >= 0) & (uv[:, 0] <= cam.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= cam.height - 1)
    ok &= (a >= depth_a.min() - cfg.depth_radius_px) & (a <= depth_a.max() + cfg.depth_radius_px)
    if not ok.any():
        return np.zeros((0, 3))
    bins = np.floor(depth_a / cfg.edge_step_px).astype(int)
    ub, inv = np.unique(bins, return_inverse=True)
    zb = np.bincount(inv, weights=depth_z) / np.bincount(inv)
    ab = (ub + 0.5) * cfg.edge_step_px
    z = np.interp(a[ok], ab, zb)
    P_cam = cam.backproject(uv[ok], depth=z)
    T = calib.T_lidar_camera
    return P_cam @ T[:3, :3].T + T[:3, 3]


def _lift(points: np.ndarray, tree, rock_p: np.ndarray, rock_n: np.ndarray, height: float,
          calib: Calibration) -> np.ndarray:
    """Rock-level points moved back along their camera rays to ``height`` [m] above the rock."""
    if height <= 0 or len(points) == 0:
        return points
    origin = calib.T_lidar_camera[:3, 3]
    r = points - origin
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    _, k = tree.query(points)
    cos = np.clip(-np.einsum("ij,ij->i", r, rock_n[k]), 0.2, 1.0)
    return points - r * (height / cos)[:, None]


def _arch_planes(arches, bay_lidar, inside, lo, hi, a, c, pts, proj, calib, cfg) -> list[ArchPlane | None]:
    """Centre planes (``lidar``) of the arches beside a found bay; one normal for all."""
    from scipy.spatial import cKDTree

    planes: list[ArchPlane | None] = [None] * len(arches)
    if not bay_lidar:
        return planes
    rock_p = np.concatenate([p for *_, p, _ in bay_lidar])
    rock_n = np.concatenate([n for *_, n in bay_lidar])
    tree = cKDTree(rock_p)
    needed = sorted({j for i, *_ in bay_lidar for j in (i, i + 1)})
    flanges, heights = {}, []
    for j in needed:
        # widened: hits at the flange's far edge fall a pixel or two outside the image edge
        # (parallax, edge noise), and clipping them would pull the centre toward the near side
        m = cfg.flange_margin_px
        band = np.flatnonzero(inside[j] & (c >= lo[j] - m) & (c <= hi[j] + m))
        if len(band) >= 10:  # the hits standing farthest out of the rock: the inner flange face
            P = pts[proj.index[band]]
            dist, k = tree.query(P)
            h = np.einsum("ij,ij->i", P - rock_p[k], rock_n[k])
            # beside the bay's rock (not the rock behind the arch that only the LiDAR sees)
            near = dist < cfg.max_flange_height
            if near.sum() < 10:
                continue
            top = np.quantile(h[near], 0.95)
            sel = near & (h > top - cfg.flange_band) & (h > 0.03)
            flanges[j] = P[sel]
            if sel.sum() >= cfg.min_flange_hits:
                heights.append(float(np.median(h[sel])))
    height = float(np.median(heights)) if heights else 0.0
    found, scat = {}, []
    c_pp = calib.camera.K[1, 2] if arches[0].horizontal else calib.camera.K[0, 2]
    for j in needed:
        half = 0.5 * (hi[j] - lo[j]) + cfg.depth_radius_px
        rock = np.flatnonzero(inside[j] & (np.abs(c - 0.5 * (lo[j] + hi[j])) < half)
                              & ((c < lo[j] - cfg.flange_margin_px) | (c > hi[j] + cfg.flange_margin_px)))
        if len(rock) < 3:
            continue
        da, dz = a[rock], proj.points_camera[rock, 2]
        e_lo = _edge_points(arches[j], 0, cfg, calib, da, dz)
        e_hi = _edge_points(arches[j], 1, cfg, calib, da, dz)
        scat.append(arch_scatter(e_lo, e_hi))
        x1, y1, x2, y2 = arches[j].box
        c0, c1 = (y1, y2) if arches[j].horizontal else (x1, x2)
        c_size = calib.camera.height if arches[j].horizontal else calib.camera.width
        if c0 <= 1 or c1 >= c_size - 1:  # cut by the image border: one "edge" is the border
            e_lo = e_hi = np.zeros((0, 3))
        if len(e_lo) >= 2 and len(e_hi) >= 2:
            # seen obliquely, the edge nearer the image centre is the outer flange at the rock,
            # the other the inner flange, ``height`` in front of it
            far_lo = float(np.median(np.abs(lo[j][inside[j]] - c_pp))) > \
                float(np.median(np.abs(hi[j][inside[j]] - c_pp)))
            if far_lo:
                e_lo = _lift(e_lo, tree, rock_p, rock_n, height, calib)
            else:
                e_hi = _lift(e_hi, tree, rock_p, rock_n, height, calib)
        found[j] = (flanges.get(j, np.zeros((0, 3))), e_lo, e_hi)
    if not found:
        return planes
    n_common = common_normal(scat, rock_n)
    for j, (flange, e_lo, e_hi) in found.items():
        plane = flange_plane(flange, n_common) if len(flange) >= cfg.min_flange_hits else None
        planes[j] = plane or fit_arch_plane(e_lo, e_hi, n_common)
    return planes


def _transform_plane(p: ArchPlane, T: np.ndarray) -> ArchPlane:
    n = T[:3, :3] @ p.normal
    hits = None if p.hits is None else p.hits @ T[:3, :3].T + T[:3, 3]
    sensor = None if p.sensor is None else T[:3, :3] @ p.sensor + T[:3, 3]
    return ArchPlane(n, float(p.d - n @ T[:3, 3]), T[:3, :3] @ p.centre + T[:3, 3], p.samples, p.from_arch, hits,
                     p.beyond, sensor)


def perceive_capture(points_lidar: np.ndarray, image: np.ndarray, calib: Calibration, *,
                     detector=None, boxes=None, scores=None, T_frame_lidar: np.ndarray | None = None,
                     frame: str = "lidar", config: FusionConfig | None = None,
                     source: str = "capture", calib_source: str = "calib.yaml") -> CaptureResult:
    """Bays of one capture.

    Args:
        points_lidar: (N, 3) scan in ``lidar`` [m].
        image: the camera image (grey or BGR uint8), of the calibration's size.
        calib: camera model and ``T_lidar_camera``.
        detector: an object with ``detect(image) -> [Detection]`` (perception.detection.ArchDetector);
            or ``boxes`` (K, 4) ``[x1, y1, x2, y2]`` [px] with optional ``scores`` (K,).
        T_frame_lidar: 4x4 pose of the LiDAR in ``frame`` (base_link: ``robot.T_base_frame(q, "lidar")``).
        source, calib_source: names for messages.

    Raises:
        BadInput: image size differs from the calibration, points not (N, 3), or every point
            behind the camera (a wrong ``T_lidar_camera``).

    """
    cfg = (config or FusionConfig()).validate()
    clock = _Clock()
    times = clock.wall
    cam = calib.camera
    img = np.asarray(image)
    if img.ndim not in (2, 3) or img.shape[0] != cam.height or img.shape[1] != cam.width:
        raise BadInput(source, f"image is {img.shape[1] if img.ndim > 1 else '?'}x{img.shape[0]} px but "
                               f"{calib_source} is for {cam.width}x{cam.height}; use the calibration of "
                               "this camera and resolution")
    pts = np.asarray(points_lidar, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise BadInput(source, f"points must be (N, 3), got {pts.shape}")
    T = np.eye(4) if T_frame_lidar is None else np.asarray(T_frame_lidar, dtype=float)

    # The scan's voxel grid and its projection need no image result: another core builds them
    # while this one detects and refines the arches (NumPy and OpenCV release the GIL).
    pre = _POOL.submit(_scan_prework, pts, calib, cfg) if len(pts) else None

    def empty(reason: str, arches=(), proj=None) -> CaptureResult:
        return CaptureResult(frame, list(arches), [None] * len(arches), [], proj, times, reason,
                             cpu_times=clock.cpu)

    if detector is not None:
        dets = detector.detect(img)
        bx = np.array([d.box for d in dets], dtype=float).reshape(-1, 4)
        sc = np.array([d.score for d in dets], dtype=float)
    elif boxes is not None:
        bx = np.asarray(boxes, dtype=float).reshape(-1, 4)
        sc = np.ones(len(bx)) if scores is None else np.asarray(scores, dtype=float).reshape(-1)
    else:
        raise BadInput(source, "give a detector or boxes")
    clock.lap("detect")
    if len(bx) == 0:
        return empty(f"{source}: no arch detected in the image")

    horizontal = bool(np.sum((bx[:, 2] - bx[:, 0]) - (bx[:, 3] - bx[:, 1])) >= 0)
    bx, sc = _merge_boxes(bx, sc, horizontal, cfg.same_arch_overlap)
    if cfg.refine_lines:
        arches = [refine_box(img, b, horizontal, s, cfg.lines) for b, s in zip(bx, sc, strict=True)]
    else:
        arches = [box_edges(b, horizontal, s) for b, s in zip(bx, sc, strict=True)]
    centre_c = [float(np.mean(e.bounds(np.array(e.a_range))[0] + e.bounds(np.array(e.a_range))[1]) / 2)
                for e in arches]
    arches = [arches[i] for i in np.argsort(centre_c)]
    clock.lap("lines")
    if len(arches) < 2:
        return empty(f"{source}: one arch only; a bay needs two adjacent arches", arches)

    proj, grid = pre.result() if pre is not None else (project_cloud(pts, calib, cfg.min_depth), None)
    clock.lap("project")
    if len(pts) and proj.behind == len(pts):
        raise BadInput(calib_source, f"every one of the {len(pts)} LiDAR points of {source} is behind "
                                     "the camera; T_lidar_camera is wrong (camera_optical looks along "
                                     "its z axis)")
    if len(proj.index) == 0:
        return empty(f"{source}: no LiDAR point lands in the image", arches, proj)

    a, c = arches[0].from_image(proj.uv)
    inside, reach, lo, hi = [], [], [], []
    for e in arches:
        a0, a1 = e.a_range
        inside.append((a >= a0) & (a <= a1))
        # a detector box may stop short of where the arch leaves the image: its end tiles'
        # lines carry on for ``extend_px`` to bound the bay beside it
        reach.append((a >= a0 - cfg.extend_px) & (a <= a1 + cfg.extend_px))
        b = e.bounds(a)
        lo.append(b[0])
        hi.append(b[1])
    candidates = []
    notes: list[str] = []
    for i in range(len(arches) - 1):
        both = (inside[i] & reach[i + 1]) | (reach[i] & inside[i + 1])
        if not both.any():
            continue
        gap = np.median(lo[i + 1][both] - hi[i][both])
        if not gap > 0:
            notes.append(f"arches {i} and {i + 1} overlap in the image; no bay between them")
            continue
        candidates.append((i, np.flatnonzero(both & (c > hi[i]) & (c < lo[i + 1]))))
    clock.lap("select")

    kept = []
    for i, cand in candidates:
        got = _cluster(pts, proj.index[cand], cfg)
        if isinstance(got, str):
            notes.append(f"bay between arches {i} and {i + 1}: {got}")
            continue
        kept.append((i, i + 1, got[0], len(cand), got[1], got[2]))
    clock.lap("cluster")

    bay_lidar = _with_normals(kept, cfg)
    clock.lap("normals")

    planes = _arch_planes(arches, [(i, raw, nc, p, n) for i, _, raw, nc, p, n in bay_lidar],
                          inside, lo, hi, a, c, pts, proj, calib, cfg)
    clock.lap("planes")

    if cfg.refine_scan and bay_lidar:
        clock.start()
        up = np.linalg.inv(T)[:3, :3] @ np.array([0.0, 0.0, 1.0]) if T_frame_lidar is not None else None
        sa = scan_arches(pts, planes, [(i, j) for i, j, *_ in bay_lidar], cfg.scan, voxel=cfg.voxel,
                         view=calib.T_lidar_camera[:3, 2], up=up, max_up=cfg.max_up, d_th=cfg.d_th,
                         min_cluster_share=cfg.min_cluster_share, min_points=cfg.min_bay_points, grid=grid)
        if isinstance(sa, str):
            notes.append(f"refinement in the scan not used: {sa}")
            bad = set(getattr(sa, "unsupported", ()))
            if bad:  # arches the scan showed false: not even the image's selection keeps their bays
                notes.append(f"arch(es) {sorted(bad)} not supported by the scan: their bays dropped")
                bay_lidar = [b for b in bay_lidar if b[0] not in bad and b[1] not in bad]
        else:
            planes = [sa.plane(k) for k in range(len(sa.offsets))]
            if sa.rejected:
                notes.append(f"arch(es) {list(sa.rejected)} not supported by the scan: dropped with their bays")
            if sa.next_arches:
                notes.append(f"{sa.next_arches} arch(es) beyond the image's found in the scan")
            bay_lidar = [(i, j, raw, ncand, p, n) for i, j, raw, ncand, p, n in sa.bays]
        clock.lap("scan")

    R, tr = T[:3, :3], T[:3, 3]
    bays = []
    for i, j, raw, ncand, p, n in bay_lidar:
        if planes[i] is None or planes[j] is None:
            notes.append(f"bay between arches {i} and {j}: an arch plane could not be estimated")
            continue
        s_i = arches[i].score if i < len(arches) else arches[j].score
        s_j = arches[j].score if j < len(arches) else s_i
        score = min(s_i, s_j) * len(raw) / max(ncand, 1)
        bays.append(BayObservation(i, j, p @ R.T + tr, n @ R.T, raw, ncand, float(np.clip(score, 0, 1))))
    planes = [None if p is None else _transform_plane(p, T) for p in planes]
    clock.lap("transform")
    reason = None if bays else f"{source}: no bay found (" + ("; ".join(notes) or "no points between arches") + ")"
    return CaptureResult(frame, arches, planes, bays, proj, times, reason, notes, clock.cpu)


_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="perceive-scan")


def _scan_prework(pts: np.ndarray, calib: Calibration, cfg: FusionConfig) -> tuple:
    """The cloud's projection into the image, and its voxel grid when the scan refines."""
    proj = project_cloud(pts, calib, cfg.min_depth)
    return proj, (voxel_grid(pts, cfg.voxel) if cfg.refine_scan else None)


def _cluster(pts: np.ndarray, raw: np.ndarray, cfg: FusionConfig):
    """(scan indices kept, voxel centroids, voxel of each kept index) of the seed's clustering, or why not."""
    if len(raw) < cfg.min_bay_points:
        return f"{len(raw)} points, too few"
    P = pts[raw]
    m, largest = main_clusters(P, cfg.d_th, cfg.min_cluster_share)
    if m.sum() < cfg.min_bay_points:
        return f"largest cluster {largest} points, too few"
    inv, cent, _ = _voxels(P[m], cfg.voxel)
    if len(cent) < 3:
        return "fewer than 3 voxels"
    return raw[m], cent, inv


def _with_normals(kept, cfg: FusionConfig, up: np.ndarray | None = None) -> list:
    """Normals of each kept bay; points standing out of their neighbours (and, with ``up``, the floor) dropped."""
    out = []
    for i, j, raw, ncand, p, inv in kept:
        n, step = _estimate_normals(p, cfg.normal_k, np.zeros(3))
        rock = n @ up <= cfg.max_up if up is not None else np.ones(len(p), bool)  # facing up: the floor
        ok = rock & (step <= cfg.max_step)  # slivers of flange or web at the bay's edges stand out
        if ok.sum() >= 3:
            out.append((i, j, raw[rock[inv]], ncand, p[ok], n[ok]))
    return out


def reselect_capture(points_lidar: np.ndarray, result: CaptureResult, planes: np.ndarray, calib: Calibration, *,
                     T_frame_lidar: np.ndarray | None = None, config: FusionConfig | None = None) -> CaptureResult:
    """One capture's bays selected again in its scan between arch planes merged over every capture.

    A capture sees a piece of each ring, and on oblique views the normal its own hits give is
    degrees off (the crown's inner flange face, 2 m of it, pins no direction about its own
    length): its bays took in arch steel at one end and left rock at the other (inclined seed
    16's crown view: 7.6 deg, 20 cm at 1.5 m). The merged planes are surer (their normal from
    every capture's hits). ``planes``: (K, 4) rows ``[n, d]`` in the result's frame, in order
    along n, arch k and k + 1 bounding bay k; the result keeps the capture's arches, projection
    and times, its planes become the merged ones (k numbering them), and its bays are those of
    the merged bays the scan shows, selected as ``scan_arches`` selects them (``fixed``). A
    capture whose scan gives none keeps no bay.
    """
    cfg = (config or FusionConfig()).validate()
    pts = np.asarray(points_lidar, dtype=float)
    T = np.eye(4) if T_frame_lidar is None else np.asarray(T_frame_lidar, dtype=float)
    R, tr = T[:3, :3], T[:3, 3]
    Pl = np.asarray(planes, dtype=float).reshape(-1, 4)
    # n . (R p + t) + d = 0  ->  (R^T n) . p + (n . t + d) = 0 in the scan's frame
    n_l = Pl[:, :3] @ R
    d_l = Pl[:, :3] @ tr + Pl[:, 3]
    centre = pts.mean(axis=0) if len(pts) else np.zeros(3)
    lidar_planes = [ArchPlane(n, float(d), centre - (n @ centre + d) * n, 1, True)
                    if np.all(np.isfinite(np.r_[n, d])) else None for n, d in zip(n_l, d_l, strict=True)]
    pairs = [(k, k + 1) for k in range(len(Pl) - 1) if lidar_planes[k] is not None and lidar_planes[k + 1] is not None]
    bays = []
    notes = list(result.notes)
    if len(pts) and pairs:
        up = R.T @ np.array([0.0, 0.0, 1.0]) if T_frame_lidar is not None else None
        sa = scan_arches(pts, lidar_planes, pairs, cfg.scan, voxel=cfg.voxel,
                         view=calib.T_lidar_camera[:3, 2], up=up, max_up=cfg.max_up, d_th=cfg.d_th,
                         min_cluster_share=cfg.min_cluster_share, min_points=cfg.min_bay_points, fixed=True)
        if isinstance(sa, str):
            notes.append(f"bays between the merged planes not selected: {sa}")
        else:
            # score: the capture's own bays' mean (its detector's confidence) times the share kept
            base = float(np.mean([b.score for b in result.bays])) if result.bays else 0.5
            for i, j, raw, ncand, p, n in sa.bays:
                score = base * len(raw) / max(ncand, 1)
                bays.append(BayObservation(i, j, p @ R.T + tr, n @ R.T, raw, ncand, float(np.clip(score, 0, 1))))
    merged = [None if p is None else _transform_plane(p, T) for p in lidar_planes]
    reason = None if bays else "no bay between the merged arch planes in this capture's scan"
    return CaptureResult(result.frame, result.arches, merged, bays, result.projection, result.times, reason, notes,
                         result.cpu_times)
