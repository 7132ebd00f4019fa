"""Thermal camera simulation, the hybrid denoiser against its baselines, image quality metrics."""

import numpy as np
import pytest

from kinematics.errors import BadInput
from tests.tolerances import TOL

SCENE = {"seed": 3, "obstacles": [{"kind": "person", "position": [8.0, 1.0, 0.0]},
                                  {"kind": "machine", "position": [12.0, -2.0, 0.0], "yaw": 0.3}]}


@pytest.fixture(scope="module")
def world():
    import sim
    from sim.safety_world import SafetyWorld

    return SafetyWorld(sim.load_scene(SCENE))


def test_people_and_machines_are_warmer_than_the_rock(world):
    f = world.frame(0).infrared
    assert f.image.shape == (288, 384) and f.image.dtype == np.uint8
    person = f.instance == 0
    machine = f.instance == 1
    rock = (f.instance < 0) & np.isfinite(f.depth)
    assert person.sum() > 500 and machine.sum() > 500
    t_person, t_machine, t_rock = (np.median(f.temperature[m]) for m in (person, machine, rock))
    assert 28.0 < t_person < 36.0  # skin/clothing 30-35 C, pulled toward the air by mist
    assert t_machine > t_person > t_rock + 5
    # low contrast: the rock spans a few grey levels only
    assert np.percentile(f.clean[rock], 95) - np.percentile(f.clean[rock], 5) < 25


def test_boxes_hold_their_obstacle_and_noise_has_the_asked_std(world):
    for std in (10.0, 20.0):
        f = world.frame(1, noise_std=std).infrared
        f.validate()
        assert sorted(f.box_obstacles.tolist()) == [0, 1]
        for b, k in zip(f.boxes, f.box_obstacles, strict=True):
            x1, y1, x2, y2 = b.astype(int)
            inside = (f.instance[y1:y2, x1:x2] == k).sum()
            assert inside == (f.instance == k).sum()
        mid = (f.clean > 40) & (f.clean < 200)  # away from clipping at 0 and 255
        resid = f.image[mid].astype(float) - f.clean[mid]
        assert abs(resid.std() - std) < TOL["ir_noise_std_rel"] * std


def test_same_seed_same_frame_and_bad_models_rejected(world):
    a, b = world.frame(2).infrared.image, world.frame(2).infrared.image
    assert np.array_equal(a, b)
    assert not np.array_equal(a, world.frame(3).infrared.image)
    from sim.sensors.infrared import InfraredModel

    with pytest.raises(BadInput):
        InfraredModel(noise_std=-1)
    with pytest.raises(BadInput):
        InfraredModel(span=(40.0, 10.0))


def test_quality_metrics():
    from perception.safety.quality import mse, psnr, ssim

    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (64, 80)).astype(np.uint8)
    assert mse(a, a) == 0 and psnr(a, a) == float("inf") and ssim(a, a) == pytest.approx(1.0)
    b = np.clip(a.astype(int) + 4, 0, 255)
    assert mse(a, b) == pytest.approx(np.mean((a.astype(float) - b) ** 2))
    assert psnr(a, b) == pytest.approx(10 * np.log10(255 ** 2 / mse(a, b)))
    noisy = np.clip(a + rng.normal(0, 30, a.shape), 0, 255)
    assert ssim(a, noisy) < ssim(a, b) < 1.0
    with pytest.raises(BadInput):
        mse(a, a[:10])


@pytest.fixture(scope="module")
def clean(world):
    return world.frame(4).infrared.clean


@pytest.mark.parametrize("std", [10.0, 20.0])
def test_hybrid_matches_nlm_and_beats_the_local_filters(clean, std):
    from perception.safety import HybridDenoiser
    from perception.safety.baselines import BASELINES
    from perception.safety.quality import psnr, ssim

    rng = np.random.default_rng(int(std))
    noisy = np.clip(np.rint(clean + rng.normal(0, std, clean.shape)), 0, 255).astype(np.uint8)
    out = {k: f(noisy, std) for k, f in BASELINES.items()}
    hybrid = HybridDenoiser()(noisy, std)
    p = {k: psnr(v, clean) for k, v in out.items()}
    s = {k: ssim(v, clean) for k, v in out.items()}
    ph, sh = psnr(hybrid, clean), ssim(hybrid, clean)
    assert ph >= p["nlm"] - TOL["denoise_vs_nlm_psnr_db"] and sh >= s["nlm"] - TOL["denoise_vs_nlm_ssim"]
    for k in ("median", "mean", "wavelet"):
        assert ph > p[k] and sh > s[k], (k, ph, p[k], sh, s[k])
    assert psnr(noisy, clean) < min(p.values())


def test_noise_estimate_and_denoiser_guards(clean):
    from perception.safety import HybridDenoiser, estimate_noise_std

    rng = np.random.default_rng(5)
    for std in (5.0, 10.0, 20.0):
        noisy = np.clip(np.rint(clean + rng.normal(0, std, clean.shape)), 0, 255).astype(np.uint8)
        assert abs(estimate_noise_std(noisy) - std) < TOL["ir_noise_estimate_rel"] * std
    assert estimate_noise_std(clean) < 1.0
    with pytest.raises(BadInput):
        HybridDenoiser(search=4)
    with pytest.raises(BadInput):
        HybridDenoiser()(clean.astype(np.float32))
    fast = HybridDenoiser.fast()
    assert fast.aggressive_scale == 0.5 and fast(clean).shape == clean.shape
