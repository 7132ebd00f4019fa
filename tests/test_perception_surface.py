import numpy as np
import pytest

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.io import load_cloud
from perception.surface import ArchDesign, fit_design, overbreak_map, reconstruct_mesh, slice_profile
from tests.conftest import SHARED
from tests.perception.synth import Tunnel


def test_arch_design_signed_distance_and_arc_length():
    d = ArchDesign(9.0, 3.5)
    yz = np.array([[-4.6, 1.0], [4.5, 2.0], [0.0, 3.5 + 4.4], [0.0, 3.5 + 4.7]])
    assert np.allclose(d.signed_distance(yz), [0.1, 0.0, -0.1, 0.2])
    s = d.arc_length(np.array([[-4.5, 0.0], [-4.5, 3.5], [0.0, 8.0], [4.5, 0.0]]))
    assert np.allclose(s, [0.0, 3.5, 3.5 + np.pi * 4.5 / 2, 7.0 + np.pi * 4.5])
    assert d.height == 8.0
    with pytest.raises(BadInput):
        ArchDesign(-1.0, 3.0)


def test_overbreak_map_recovers_the_known_field():
    rng = np.random.default_rng(12)
    tun = Tunnel(seed=9, overbreak=0.25, arches=())
    pts, _, x, s = tun.rock(60000, rng, x_range=(2.0, 6.0))
    cloud = PointCloud(pts + rng.normal(scale=0.003, size=pts.shape), frame="world")
    m = overbreak_map(cloud, ArchDesign(9.0, 3.5), x_step=0.5, s_step=1.0)
    xc = 0.5 * (m.x_edges[:-1] + m.x_edges[1:])
    sc = 0.5 * (m.s_edges[:-1] + m.s_edges[1:])
    X, S = np.meshgrid(xc, sc, indexing="ij")
    ok = m.count > 50
    err = np.abs(m.mean[ok] - tun.field(X[ok], S[ok]))
    assert ok.sum() > 100 and np.median(err) < 0.01, np.median(err)
    summ = m.summary()
    assert 0.15 < summ["max_overbreak_m"] <= 0.27 and summ["max_underbreak_m"] < 0.02


def test_fit_design_finds_an_offset_line():
    rng = np.random.default_rng(13)
    tun = Tunnel(seed=1, overbreak=0.0, arches=())
    pts, *_ = tun.rock(8000, rng, x_range=(0.0, 0.5))
    pts[:, 1:] += (0.4, -0.3)
    placed, dev = fit_design(slice_profile(PointCloud(pts), 0.0, 0.5), ArchDesign(9.0, 3.5, z0=-0.2))
    assert abs(placed.y0 - 0.4) < 0.01 and abs(placed.z0 + 0.3) < 0.01
    assert np.nanmax(np.abs(dev)) < 0.01


def test_ball_pivoting_mesh_interpolates_the_points():
    rng = np.random.default_rng(14)
    tun = Tunnel(seed=2, overbreak=0.0, arches=())
    pts, *_ = tun.rock(6000, rng, x_range=(0.0, 2.0))
    mesh = reconstruct_mesh(PointCloud(pts), inside=np.array([1.0, 0.0, 3.5]))
    true_area = 2.0 * (2 * 3.5 + np.pi * 4.5)
    assert 0.85 * true_area < mesh.area() <= 1.02 * true_area, mesh.area()
    used = np.unique(mesh.triangles)
    assert np.allclose(mesh.vertices[used], pts[used])  # vertices are measured points
    with pytest.raises(BadInput):
        reconstruct_mesh(PointCloud(pts[:5]))


def test_real_mine_profile_near_x10_is_5_3_by_5_5_m():
    cloud = load_cloud(SHARED / "data/real/mine_pcr_jinchuan/2025-04-21-11-04-46.pcd")
    sl = slice_profile(cloud, 10.0, 10.5)
    print(f"mine 04-21 slice x in [10, 10.5): {len(sl.yz)} points, width {sl.width:.2f} m, "
          f"height {sl.height:.2f} m")
    assert abs(sl.width - 5.3) < 0.15 and abs(sl.height - 5.5) < 0.15
    # the horseshoe fits an arch of its width: most points within 0.3 m of the placed line
    placed, dev = fit_design(sl, ArchDesign(sl.width, sl.height - sl.width / 2,
                                            y0=float(np.median(sl.yz[:, 0])),
                                            z0=float(sl.yz[:, 1].min())))
    assert np.nanmedian(np.abs(dev)) < 0.3
