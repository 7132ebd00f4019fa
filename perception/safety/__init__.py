"""Safety and mobility (seed 001): infrared denoising and detection, dual 4D radar, fusion, passable region."""

from perception.safety.capture import SafetyCapture, load_safety_capture
from perception.safety.denoise import HybridDenoiser, estimate_noise_std
from perception.safety.detector import InfraredDetector
from perception.safety.frame import SafetyConfig, SafetyPipeline, SafetyResult
from perception.safety.fusion import fuse
from perception.safety.obstacle import Obstacle
from perception.safety.passable import PassableConfig, PassableRegion, passable_region
from perception.safety.radar import RadarClusters, RadarConfig, process_radars

__all__ = ["HybridDenoiser", "InfraredDetector", "Obstacle", "PassableConfig", "PassableRegion", "RadarClusters",
           "RadarConfig", "SafetyCapture", "SafetyConfig", "SafetyPipeline", "SafetyResult", "estimate_noise_std",
           "fuse", "load_safety_capture", "passable_region", "process_radars"]
