import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters import (
    AngleCrop,
    FilterChain,
    PassThrough,
    RadiusOutlier,
    RangeCrop,
    StatisticalOutlier,
    VoxelDownsample,
)
from tests.perception.synth import Tunnel
from tests.tolerances import TOL


def _grid():
    g = np.stack(np.meshgrid(np.arange(-2, 3), np.arange(-2, 3), np.arange(-2, 3)), -1).reshape(-1, 3)
    return PointCloud(g.astype(float), {"id": np.arange(len(g))})


def test_passthrough_range_angle_remove_what_they_say():
    c = _grid()
    r = PassThrough(x=(0, 2), z=(-1, 1)).apply(c)
    assert r.removed == 125 - 3 * 5 * 3 and np.all(r.cloud.points[:, 0] >= 0)
    r = RangeCrop(min_range=1.5, max_range=2.0).apply(c)
    d = np.linalg.norm(c.points, axis=1)
    assert r.removed == int(((d < 1.5) | (d > 2.0)).sum())
    r = AngleCrop(exclude_deg=((315, 45),)).apply(c)  # the sector in front (x > |y|) goes
    az = np.degrees(np.arctan2(c.points[:, 1], c.points[:, 0])) % 360
    gone = ((az >= 315) | (az <= 45)) & ~((c.points[:, 0] == 0) & (c.points[:, 1] == 0))
    assert r.removed == int(gone.sum()) + 5  # the 5 points on the z axis have azimuth 0
    assert r.cloud.fields["id"].tolist() == c.fields["id"][r.kept_index].tolist()


def test_voxel_centroids():
    p = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [0.51, 0, 0]])
    r = VoxelDownsample(0.1).apply(PointCloud(p, {"intensity": np.array([1.0, 3.0, 5.0])}))
    assert r.removed == 1
    got = sorted(map(tuple, np.round(r.cloud.points, 6)))
    assert got == [(0.02, 0.02, 0.02), (0.51, 0.0, 0.0)]
    assert sorted(r.cloud.fields["intensity"].tolist()) == [2.0, 5.0]


def _noisy_plane(seed=0):
    rng = np.random.default_rng(seed)
    return np.vstack([rng.uniform(0, 5, (4000, 3)) * [1, 1, 0.01], rng.uniform(0, 5, (80, 3))])


def test_statistical_matches_open3d_oracle():
    import open3d as o3d

    p = _noisy_plane()
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    _, ind = pc.remove_statistical_outlier(21, 1.5)  # Open3D counts the point itself
    ours = StatisticalOutlier(n=20, alpha=1.5).apply(PointCloud(p))
    assert ours.kept_index.tolist() == sorted(ind)


def test_radius_matches_brute_force_and_open3d():
    import open3d as o3d
    from scipy.spatial.distance import cdist

    p = _noisy_plane(1)
    ours = RadiusOutlier(radius=0.2, k=3).keep_mask(PointCloud(p))
    d = cdist(p, p)
    assert np.array_equal(ours, (d <= 0.2).sum(axis=1) - 1 > 3)  # seed 001: removed if count <= k
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    _, ind = pc.remove_radius_outlier(5, 0.2)  # >= 5 points including itself
    o3d_mask = np.zeros(len(p), bool)
    o3d_mask[ind] = True
    assert (o3d_mask == ours).mean() > 0.999  # Open3D differs on a few points right at the radius


def test_chain_from_config_reports_and_rejects_unknown():
    chain = FilterChain.from_config([{"type": "range", "min_range": 0.5, "max_range": 3.0},
                                     {"type": "voxel", "size": 0.5},
                                     {"type": "angle", "exclude_deg": [[90, 180]]}])
    c = _grid()
    out, res = chain.apply(c)
    assert [r.name for r in res] == ["range", "voxel", "angle"]
    assert sum(r.removed for r in res) == len(c) - len(out)
    with pytest.raises(BadInput, match="known"):
        FilterChain.from_config([{"type": "voxel", "sise": 0.1}])
    with pytest.raises(BadInput, match="unknown filter type"):
        FilterChain.from_config([{"type": "median"}])
    with pytest.raises(BadInput):
        RangeCrop(min_range=3, max_range=1)


@settings(max_examples=25, deadline=None)
@given(st.integers(10, 300), st.floats(0.05, 2.0), st.floats(0.5, 3.0), st.integers(0, 2 ** 31))
def test_selecting_filters_keep_a_subset_and_count(n, size, alpha, seed):
    rng = np.random.default_rng(seed)
    c = PointCloud(rng.normal(size=(n, 3)), {"i": np.arange(n)})
    for f in (RadiusOutlier(radius=size, k=2), StatisticalOutlier(n=5, alpha=alpha), RangeCrop(0.3, 2.0)):
        r = f.apply(c)
        assert r.removed + len(r.cloud) == n
        assert set(r.cloud.fields["i"].tolist()) <= set(range(n))
        assert np.array_equal(r.cloud.points, c.points[r.cloud.fields["i"]])
    v = VoxelDownsample(size).apply(c)
    assert 1 <= len(v.cloud) <= n and v.removed == n - len(v.cloud)


def test_outlier_chain_removes_95pct_keeps_98pct():
    """Tunnel surface seen from the boom with dust (random) and mist clumps (clustered) injected."""
    rng = np.random.default_rng(4242)
    tun = Tunnel(seed=8, length=8.0, arches=(3.0, 4.0, 5.0))
    surf = np.vstack([tun.rock(40000, rng)[0], tun.ribs(1500, rng), tun.floor(17000, rng)])
    surf += rng.normal(scale=0.005, size=surf.shape)
    # random dust: uniform inside the tunnel's cross-section (0.3 m or more from the surface)
    dust = np.c_[rng.uniform(0, 8, 1500), rng.uniform(-4.2, 4.2, 1500), rng.uniform(0.3, 7.5, 1500)]
    # clustered: 150 clumps of 6 points within 3 cm
    centres = np.c_[rng.uniform(0, 8, 150), rng.uniform(-4.0, 4.0, 150), rng.uniform(0.5, 7.0, 150)]
    clumps = (centres[:, None, :] + rng.normal(scale=0.015, size=(150, 6, 3))).reshape(-1, 3)
    out = np.vstack([dust, clumps])
    from scipy.spatial import cKDTree

    out = out[cKDTree(surf).query(out)[0] > 0.3]  # only genuine outliers
    pts = np.vstack([surf, out])
    label = np.r_[np.zeros(len(surf), bool), np.ones(len(out), bool)]
    chain = FilterChain.from_config([{"type": "radius", "radius": 0.25, "k": 8},
                                     {"type": "statistical", "n": 20, "alpha": 2.0}])
    kept, res = chain.apply(PointCloud(pts, {"outlier": label}))
    removed_share = 1 - kept.fields["outlier"].sum() / label.sum()
    kept_share = (~kept.fields["outlier"]).sum() / (~label).sum()
    print(f"outliers removed {removed_share:.4f}, surface kept {kept_share:.4f}, "
          f"{[(r.name, r.removed) for r in res]}")
    assert removed_share >= TOL["outlier_removed_min"]
    assert kept_share >= TOL["inlier_kept_min"]
