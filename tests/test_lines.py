"""Line refinement (perception.lines): (rho, theta), merging, NMS, and edges of drawn arches."""

from __future__ import annotations

import numpy as np
import pytest

from perception.lines import (
    KERNEL_FALLING,
    KERNEL_RISING,
    Line,
    LineConfig,
    box_edges,
    edge_image,
    merge_lines,
    nms_lines,
    refine_box,
    to_lines,
)
from perception.lines.edges import veil


def _band_image(lo, hi, horizontal: bool, size=(240, 320), seed=0, colour=False):
    """Bright rock with texture, a dark band between c = lo(a) and hi(a) (callables)."""
    rng = np.random.default_rng(seed)
    h, w = size
    img = np.clip(170 + rng.normal(0, 6, size), 0, 255)
    rows, cols = np.mgrid[0:h, 0:w]
    a, c = (cols, rows) if horizontal else (rows, cols)
    band = (c >= lo(a)) & (c < hi(a))
    img[band] = np.clip(70 + rng.normal(0, 6, band.sum()), 0, 255)
    img = img.astype(np.uint8)
    if colour:
        img = np.dstack([img, img, (img * 0.8).astype(np.uint8)])
    return img


def test_rho_theta_of_segments():
    lines = to_lines(np.array([[10.0, 0.0, 10.0, 50.0],      # vertical at x = 10
                               [0.0, 0.0, 10.0, 100.0],      # tilted 5.7 deg
                               [0.0, 5.0, 50.0, 5.0]]))      # horizontal: not an arch edge
    assert len(lines) == 2
    assert lines[0].rho == pytest.approx(10.0) and lines[0].theta == pytest.approx(0.0)
    assert lines[0].length == pytest.approx(50.0)
    t = lines[1]
    for x, y in ((0.0, 0.0), (10.0, 100.0), (5.0, 50.0)):  # every point of the segment on the line
        assert x * np.cos(t.theta) + y * np.sin(t.theta) == pytest.approx(t.rho, abs=1e-9)
    assert float(t.x_at(50.0)) == pytest.approx(5.0)
    flipped = to_lines(np.array([[10.0, 100.0, 0.0, 0.0]]))[0]  # direction does not matter
    assert (flipped.rho, flipped.theta) == pytest.approx((t.rho, t.theta))


def test_merge_joins_pieces_of_one_edge_and_nms_keeps_one_per_edge():
    pieces = [Line(20.0, 0.0, 40.0, 0.0, 40.0), Line(20.8, 0.01, 30.0, 50.0, 80.0),
              Line(60.0, 0.0, 25.0, 0.0, 25.0), Line(23.0, 0.0, 10.0, 0.0, 10.0)]
    merged = merge_lines(pieces, rho_tol=1.5, theta_tol=np.radians(2))
    assert len(merged) == 3
    m = merged[0]
    assert m.length == pytest.approx(70.0) and (m.y0, m.y1) == (0.0, 80.0)
    assert 20.0 < m.rho < 20.8
    kept = nms_lines(merged, min_separation=4.0, y_mid=40.0)
    assert [round(k.rho) for k in kept] == [20, 60]  # the 23 px line is the same edge as 20


def test_kernels_are_the_two_polarities_of_vertical_edges():
    assert np.array_equal(KERNEL_FALLING, -KERNEL_RISING)
    step = np.zeros((20, 20), np.uint8)
    step[:, 10:] = 200
    e = edge_image(step)
    assert e[10, 9:11].min() > 100 and e[10, :7].max() == 0 and e[10, 13:].max() == 0
    assert np.array_equal(edge_image(255 - step), e)  # both polarities respond alike


@pytest.mark.parametrize("horizontal", [True, False])
@pytest.mark.parametrize("colour", [False, True])
def test_refined_edges_of_a_straight_band(horizontal, colour):
    lo, hi = (lambda a: 100 + 0.1 * a), (lambda a: 130 + 0.1 * a)
    img = _band_image(lo, hi, horizontal, colour=colour)
    a1 = 320 if horizontal else 240
    box = [0, 95, 320, 170] if horizontal else [95, 0, 170, 240]
    e = refine_box(img, box, score=0.8)
    assert e.horizontal == horizontal and e.refined.all() and e.score == 0.8
    a = np.arange(10, a1 - 10, 5.0)
    got_lo, got_hi = e.bounds(a)
    assert np.max(np.abs(got_lo - lo(a))) < 1.5
    assert np.max(np.abs(got_hi - hi(a))) < 1.5


def test_tiles_follow_a_curved_band_the_seed_single_line_does_not():
    lo = lambda a: 100 + 40 * ((a - 160) / 160) ** 2  # noqa: E731
    hi = lambda a: lo(a) + 25  # noqa: E731
    img = _band_image(lo, hi, True)
    box = [0, 95, 320, 170]
    a = np.arange(5, 315, 5.0)
    tiled = refine_box(img, box, config=LineConfig(tile_px=60))
    seed = refine_box(img, box, config=LineConfig(tile_px=1000))
    err_tiled = np.max(np.abs(tiled.bounds(a)[0] - lo(a)))
    err_seed = np.max(np.abs(seed.bounds(a)[0] - lo(a)))
    assert len(seed.tiles) == 1 and len(tiled.tiles) == 5
    assert err_tiled < 5.0 < err_seed


def test_outer_pick_ignores_a_line_inside_the_band_and_debug_is_kept():
    lo, hi = (lambda a: 0 * a + 100), (lambda a: 0 * a + 140)
    img = _band_image(lo, hi, True)
    img[118:122, :] = 20  # a long dark line inside the band (an I-section's inner edge)
    box = [0, 95, 320, 145]
    outer = refine_box(img, box, config=LineConfig(tile_px=1000), keep_debug=True)
    a = np.array([160.0])
    assert abs(outer.bounds(a)[0][0] - 100) < 1.5 and abs(outer.bounds(a)[1][0] - 140) < 1.5
    d = outer.debug[0]
    assert len(d.segments) >= len(d.merged) >= len(d.kept) == 2


def test_box_fallbacks():
    e = box_edges([10, 20, 300, 60], horizontal=True, score=0.5)
    lo, hi = e.bounds(np.array([15.0, 200.0]))
    assert np.allclose(lo, 20) and np.allclose(hi, 60) and not e.refined.any()
    flat = np.full((80, 320), 128, np.uint8)  # nothing to find: the box's sides
    r = refine_box(flat, [0, 20, 320, 60])
    assert not r.refined.any()
    assert np.allclose(r.bounds(np.array([100.0]))[0], 20)


@pytest.mark.parametrize("gain, glare, noise", [(0.15, 120, 4), (0.2, 110, 6)])
def test_edges_seen_through_dust_are_found_on_the_stretched_brightness(gain, glare, noise):
    # Dust dims the wall (gain) and adds the headlight's veiling glare; the colour camera's
    # per-channel noise stays and rules the near-grey rock's saturation (the dusty scene's
    # images: LSD found none of 70 tiles' edges).
    lo, hi = (lambda a: 100 + 0.1 * a), (lambda a: 130 + 0.1 * a)
    clear = _band_image(lo, hi, True, colour=True).astype(float)
    rng = np.random.default_rng(1)
    img = np.clip(gain * clear + glare + rng.normal(0, noise, clear.shape), 0, 255).astype(np.uint8)
    assert veil(img) >= LineConfig().stretch_veil > veil(clear.astype(np.uint8))
    box = [0, 95, 320, 170]
    plain = refine_box(img, box, config=LineConfig(stretch_retry=False))
    e = refine_box(img, box)
    assert not plain.refined.any()
    assert e.refined.all()
    a = np.arange(10, 310, 5.0)
    got_lo, got_hi = e.bounds(a)
    assert np.max(np.abs(got_lo - lo(a))) < 2.0
    assert np.max(np.abs(got_hi - hi(a))) < 2.0


def test_a_dim_image_without_a_veil_is_not_stretched():
    # A dim, noisy image whose darkest pixels are dark (no glare: a dark heading, not dust) keeps
    # the plain edges only: stretched, rock texture shows lines too (the inclined scene's dim
    # views lost precision so). The same image would be refined with the veil test off.
    lo, hi = (lambda a: 100 + 0.1 * a), (lambda a: 130 + 0.1 * a)
    clear = _band_image(lo, hi, True, colour=True).astype(float)
    rng = np.random.default_rng(1)
    img = np.clip(0.15 * clear + 20 + rng.normal(0, 4, clear.shape), 0, 255).astype(np.uint8)
    box = [0, 95, 320, 170]
    assert veil(img) < LineConfig().stretch_veil
    assert not refine_box(img, box).refined.any()
    assert refine_box(img, box, config=LineConfig(stretch_veil=0.0)).refined.all()
    e = edge_image(img[95:170], stretch=True)
    assert e.shape == (75, 320) and e.dtype == np.uint8
