"""One safety frame end to end: denoise the infrared image, detect, process both radars, fuse, passable.

``SafetyPipeline`` is built once per sensor set (mounts, intrinsics, models) and called per
frame; every stage's wall time is kept in ``SafetyResult.timings`` [ms].
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from perception.safety.denoise import HybridDenoiser
from perception.safety.fusion import fuse
from perception.safety.passable import PassableConfig, PassableRegion, passable_region
from perception.safety.radar import RadarClusters, RadarConfig, process_radars

__all__ = ["SafetyConfig", "SafetyPipeline", "SafetyResult"]


@dataclass(frozen=True)
class SafetyConfig:
    """Settings of every stage; ``min_overlap``: share of a cluster's pixels inside a box to fuse."""

    radar: RadarConfig = field(default_factory=RadarConfig)
    passable: PassableConfig = field(default_factory=PassableConfig)
    denoise: HybridDenoiser = field(default_factory=HybridDenoiser.fast)
    min_overlap: float = 0.3

    def validate(self) -> None:
        """Each part validates itself when built; the overlap share must lie in (0, 1]."""
        from kinematics.errors import BadInput

        if not 0 < self.min_overlap <= 1:
            raise BadInput("SafetyConfig", f"min_overlap must be in (0, 1], got {self.min_overlap}")

    def __post_init__(self) -> None:
        self.validate()


@dataclass(frozen=True)
class SafetyResult:
    """``obstacles`` (list of ``Obstacle``), ``passable``, ``radar``, ``detections``, ``denoised``, ``timings``."""

    obstacles: list
    passable: PassableRegion
    radar: RadarClusters
    detections: list
    denoised: np.ndarray
    timings: dict


class SafetyPipeline:
    """The safety branch for one sensor set.

    Args:
        mounts: 4x4 ``T_base_link_sensor`` of ``infrared``, ``radar_left``, ``radar_right``.
        K: (3, 3) infrared intrinsics.
        config: ``SafetyConfig``.
        detector: an object with ``detect(image) -> [Detection]`` (``InfraredDetector``), or
            None for radar alone.

    """

    def __init__(self, mounts: dict, K: np.ndarray, config: SafetyConfig | None = None, detector=None) -> None:
        self.mounts = {k: np.asarray(v, float) for k, v in mounts.items()}
        self.K = np.asarray(K, float)
        self.config = config or SafetyConfig()
        self.detector = detector

    def process(self, image: np.ndarray, clouds: dict) -> SafetyResult:
        """One frame: the (H, W) uint8 infrared image and the radar clouds (each in its frame)."""
        t = {}
        t0 = time.perf_counter()
        den = self.config.denoise(image)
        t1 = time.perf_counter()
        t["denoise"] = (t1 - t0) * 1e3
        dets = self.detector.detect(den) if self.detector is not None else []
        t2 = time.perf_counter()
        t["detect"] = (t2 - t1) * 1e3
        radar = process_radars(clouds, self.mounts, self.config.radar)
        t3 = time.perf_counter()
        t["radar"] = (t3 - t2) * 1e3
        obstacles = fuse(dets, radar, self.K, self.mounts["infrared"], self.config.min_overlap)
        t4 = time.perf_counter()
        t["fuse"] = (t4 - t3) * 1e3
        region = passable_region(radar, obstacles, self.config.passable)
        t5 = time.perf_counter()
        t["passable"] = (t5 - t4) * 1e3
        t["total"] = (t5 - t0) * 1e3
        return SafetyResult(obstacles, region, radar, dets, den, t)
