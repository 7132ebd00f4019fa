"""Design lines, the labelled tunnel mesh and the sprayed state."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kinematics.errors import BadInput
from sim import Material, Profile, arch_profile, build_tunnel, load_scene
from tests.tolerances import TOL


def analytic_offset(kind, width, h, yz):
    """Independent radial offset from the design line (valid away from the floor)."""
    y, z = yz[:, 0], yz[:, 1]
    r = width / 2
    if kind == "arch":
        return np.where(z <= h, np.abs(y) - r, np.hypot(y, z - h) - r)
    if kind == "circle":
        return np.hypot(y, z - h) - r
    # horseshoe: crown above the springline; side arcs of radius 2r centred across
    side = np.where(y < 0, np.hypot(y - r, z - h), np.hypot(y + r, z - h)) - 2 * r
    return np.where(z >= h, np.hypot(y, z - h) - r, side)


@pytest.mark.parametrize("kind, h", [("arch", 3.5), ("circle", 3.0), ("horseshoe", 3.5)])
def test_profiles_are_continuous_closed_to_the_floor_with_unit_inward_normals(kind, h):
    P = Profile(kind, 9.0, h)
    yz, n, s = P.sample(0.05)
    assert np.allclose(np.linalg.norm(n, axis=1), 1)
    assert abs(yz[0, 1]) < 1e-9 and abs(yz[-1, 1]) < 1e-9 and yz[0, 0] < 0 < yz[-1, 0]
    step = np.linalg.norm(np.diff(yz, axis=0), axis=1)
    assert step.max() <= 0.05 + 1e-9 and step.min() > 0.045
    # inward: a step along the normal goes toward the tunnel's centre line
    assert np.all(np.sum(n * (np.array([0, h * 0.6]) - yz), axis=1) > 0)
    assert np.abs(analytic_offset(kind, 9.0, h, yz)).max() < TOL["sim_profile_m"] * 1e3
    assert np.abs(P.offset(yz)).max() < TOL["sim_profile_m"]


def test_arch_profile_matches_profile_class():
    yz, n, s = arch_profile(9.0, 3.5, 0.3)
    yz2, n2, s2 = Profile("arch", 9.0, 3.5).sample(0.3)
    assert np.allclose(yz, yz2) and np.allclose(n, n2) and np.allclose(s, s2)


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(["arch", "circle", "horseshoe"]), frac=st.floats(0.02, 0.98),
       d=st.floats(-0.5, 0.5))
def test_offset_of_a_point_pushed_along_the_normal_is_the_push(kind, frac, d):
    h = 3.0 if kind == "circle" else 3.5
    P = Profile(kind, 9.0, h)
    yz, n = P.evaluate(np.array([frac * P.length]))
    q = yz - d * n  # outward by d
    off, s = P.nearest(q)
    assert off[0] == pytest.approx(d, abs=1e-9)
    assert s[0] == pytest.approx(frac * P.length, abs=1e-9)
    if q[0, 1] > 0.6:
        assert analytic_offset(kind, 9.0, h, q)[0] == pytest.approx(d, abs=1e-9)


@pytest.fixture(scope="module")
def tunnel():
    return build_tunnel(load_scene(None))


def test_mesh_has_every_material_and_arch_instances(tunnel):
    tunnel.validate()
    counts = np.bincount(tunnel.materials, minlength=len(Material))
    for m in (Material.ROCK, Material.FLOOR, Material.ARCH, Material.FACE):
        assert counts[m] > 0
    arch_tris = tunnel.materials == Material.ARCH
    assert np.all((tunnel.instances >= 0) == arch_tris)
    assert sorted(set(tunnel.instances[arch_tris].tolist())) == [0, 1, 2, 3]


def test_rock_lies_within_overbreak_outside_the_design_line(tunnel):
    ns, nx = tunnel.rock_shape
    rt = tunnel.rock_triangles
    assert rt.max() == ns * nx - 1 and np.all(tunnel.materials[: len(rt)] == Material.ROCK)
    pts = tunnel.rock_points.reshape(-1, 3)
    off = analytic_offset("arch", 9.0, 3.5, pts[:, 1:])
    above = pts[:, 2] > 0.05
    assert off[above].min() >= -1e-9 and off[above].max() <= 0.10 + 1e-9
    assert off.max() > 0.09  # the field uses its range
    assert np.std(np.diff(tunnel.rock_offset, axis=1)) > 0.005  # roughness is there


def test_rock_mesh_normals_are_the_rocks_own():
    smooth = build_tunnel(load_scene(None).replace(**{"tunnel.overbreak": 0.0, "tunnel.roughness": 0.0}))
    inner = (slice(2, -2), slice(2, -2))  # away from the floor's corner and the grid's ends
    assert np.allclose(smooth.rock_mesh_normals[inner], smooth.rock_normals[inner], atol=0.02)
    rough = build_tunnel(load_scene("sim/scenes/large_overbreak.yaml"))
    n, G = rough.rock_mesh_normals, rough.rock_points
    assert np.allclose(np.linalg.norm(n, axis=2), 1)
    # perpendicular to the rock's own tangents, on the tunnel's side
    for t in (G[2:, 1:-1] - G[:-2, 1:-1], G[1:-1, 2:] - G[1:-1, :-2]):
        t = t / np.linalg.norm(t, axis=2, keepdims=True)
        assert np.abs(np.einsum("ijk,ijk->ij", n[1:-1, 1:-1], t)).max() < 1e-9
    c = np.einsum("ijk,ijk->ij", n, rough.rock_normals)
    assert c.min() > 0 and np.degrees(np.arccos(np.median(c))) > 10  # they lean off the design line


def test_arches_are_i_sections_at_their_x(tunnel):
    v = tunnel.vertices
    for k, x in enumerate(tunnel.arch_x):
        tri = tunnel.triangles[tunnel.instances == k]
        p = v[np.unique(tri)]
        assert np.all(np.abs(p[:, 0] - x) <= 0.075 + 1e-9)
        off = tunnel.radial_offset(p)
        assert off.min() == pytest.approx(-0.15, abs=1e-9) and off.max() == pytest.approx(0.0, abs=1e-9)
        # web: vertices at |x - x_k| = thickness / 2 between the flanges
        web = np.isclose(np.abs(p[:, 0] - x), 0.006)
        assert web.any() and np.all((off[web] <= -0.012 + 1e-9) & (off[web] >= -0.15 + 0.012 - 1e-9))


def test_deterministic_for_a_seed_and_different_for_another():
    a = build_tunnel(load_scene({"seed": 11}))
    b = build_tunnel(load_scene({"seed": 11}))
    c = build_tunnel(load_scene({"seed": 12}))
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.triangles, b.triangles)
    assert not np.allclose(a.rock_offset, c.rock_offset)
    assert np.abs(a.rock_offset - c.rock_offset).max() > 0.02


@pytest.mark.parametrize("kind", ["circle", "horseshoe"])
def test_other_profiles_build(kind):
    t = build_tunnel(load_scene({"tunnel": {"profile": kind, "wall_height": 3.0}}))
    pts = t.rock_points.reshape(-1, 3)
    off = analytic_offset(kind, 9.0, 3.0, pts[:, 1:])
    assert off[pts[:, 2] > 0.6].min() >= -1e-9 and off.max() <= 0.1 + 1e-9


def test_clutter_is_off_by_default_and_inside_the_arches_when_on(tunnel):
    assert tunnel.clutter == ()
    t = build_tunnel(load_scene({"clutter": {"duct": True, "pipe": True, "cables": True, "lamps": True}}))
    kinds = {c.kind for c in t.clutter}
    assert kinds == {"duct", "pipe", "cable", "lamp"}
    for m in (Material.DUCT, Material.PIPE, Material.CABLE, Material.LAMP):
        assert np.any(t.materials == m)
    for item in t.clutter:
        tri = t.triangles[t.materials == item.material]
        p = t.vertices[np.unique(tri)]
        assert t.radial_offset(p).max() < -t.depth  # clear of the inner flanges
    duct = next(c for c in t.clutter if c.kind == "duct")
    on = np.array([[5.0, duct.centre[0] + duct.radius, duct.centre[1]]])
    assert duct.distance(on)[0] == pytest.approx(0.0, abs=1e-12)


def test_sprayed_surface_moves_inward_by_the_thickness(tunnel):
    ns, nx = tunnel.rock_shape
    t = np.zeros((ns, nx))
    t[:, (tunnel.rock_x > 9.2) & (tunnel.rock_x < 9.8)] = 0.05
    after = tunnel.sprayed(t)
    moved = np.linalg.norm(after.rock_points - tunnel.rock_points, axis=-1)
    assert np.allclose(moved, t)
    assert np.allclose(after.rock_offset, tunnel.rock_offset - t)
    assert np.any(after.materials == Material.SHOTCRETE)
    sc = after.triangles[after.materials == Material.SHOTCRETE]
    xs = after.vertices[sc][:, :, 0].mean(axis=1)
    assert xs.min() > 9.0 and xs.max() < 10.0
    # a function of position gives the same
    f = tunnel.sprayed(lambda p: np.where((p[:, 0] > 9.2) & (p[:, 0] < 9.8), 0.05, 0.0))
    assert np.allclose(f.vertices, after.vertices)
    with pytest.raises(BadInput, match="one per rock vertex"):
        tunnel.sprayed(np.zeros(5))
    with pytest.raises(BadInput, match=">= 0"):
        tunnel.sprayed(-t - 0.01)
