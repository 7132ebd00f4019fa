"""The tunnel as one triangle mesh with a material and an instance label per triangle."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import BadInput
from sim.materials import Material
from sim.profile import Profile
from sim.tunnel.clutter import ClutterItem, clutter_items, clutter_mesh
from sim.tunnel.rock import grid_triangles, rock_grid
from sim.tunnel.steel_arch import i_section

__all__ = ["Tunnel", "build_tunnel"]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Tunnel:
    """A synthetic tunnel section in ``world`` (x along the axis, z up, floor z = 0).

    Attributes:
        vertices: (V, 3) [m]. The first ``rock_shape[0] * rock_shape[1]`` vertices are the rock
            grid, row-major over (s, x): vertex i * nx + j sits at arc length ``rock_s[i]``
            and x ``rock_x[j]``.
        triangles: (T, 3) int32 indices into ``vertices``.
        materials: (T,) uint8 ``Material`` per triangle.
        instances: (T,) int16: the arch index k for steel-arch triangles, -1 otherwise.
        profile: the design line; arch_x: (count,) world x of each arch's centre [m].
        rock_s: (ns,), rock_x: (nx,) [m]; rock_offset: (ns, nx) distance of the rock (or of
            the sprayed surface) outside the design line [m]; thickness: (ns, nx) sprayed
            thickness [m] (zeros before spraying).
        length, flange_width, depth: from the scene [m]; clutter: the enabled items.

    """

    vertices: np.ndarray
    triangles: np.ndarray
    materials: np.ndarray
    instances: np.ndarray
    profile: Profile
    arch_x: np.ndarray
    rock_s: np.ndarray
    rock_x: np.ndarray
    rock_offset: np.ndarray
    thickness: np.ndarray
    length: float
    flange_width: float
    depth: float
    clutter: tuple[ClutterItem, ...] = field(default=())

    def validate(self) -> None:
        """Shapes and index ranges."""
        V, T = len(self.vertices), len(self.triangles)
        if self.vertices.shape != (V, 3) or self.triangles.shape != (T, 3):
            raise BadInput("tunnel", "vertices must be (V, 3) and triangles (T, 3)")
        if self.materials.shape != (T,) or self.instances.shape != (T,):
            raise BadInput("tunnel", "materials and instances need one value per triangle")
        if T and (self.triangles.min() < 0 or self.triangles.max() >= V):
            raise BadInput("tunnel", "triangle indices out of range")
        if self.rock_offset.shape != self.rock_shape or self.thickness.shape != self.rock_shape:
            raise BadInput("tunnel", f"rock fields must have shape {self.rock_shape}")

    @property
    def rock_shape(self) -> tuple[int, int]:
        """(ns, nx) of the rock grid."""
        return (len(self.rock_s), len(self.rock_x))

    @property
    def rock_points(self) -> np.ndarray:
        """(ns, nx, 3) rock (or sprayed) surface vertices in ``world`` [m]."""
        ns, nx = self.rock_shape
        return self.vertices[: ns * nx].reshape(ns, nx, 3)

    @property
    def rock_triangles(self) -> np.ndarray:
        """(2 (ns-1)(nx-1), 3) triangles of the rock (or sprayed) surface.

        They index ``rock_points.reshape(-1, 3)`` (and ``vertices``): the surface to plan on
        and to cover.
        """
        ns, nx = self.rock_shape
        return self.triangles[: 2 * (ns - 1) * (nx - 1)]

    @property
    def rock_normals(self) -> np.ndarray:
        """(ns, nx, 3) unit normals of the design line at the rock vertices, into the tunnel."""
        _, nrm = self.profile.evaluate(self.rock_s)
        out = np.zeros((*self.rock_shape, 3))
        out[..., 1:] = nrm[:, None, :]
        return out

    @property
    def rock_mesh_normals(self) -> np.ndarray:
        """(ns, nx, 3) unit normals of the rock (or sprayed) surface itself at its vertices, into the tunnel.

        From the grid's neighbours (central differences along s and x, one-sided at the
        edges): on rough or overbroken rock they lean off the design line's normals
        (``rock_normals``) by what the rock does (large_overbreak: 22 deg median per vertex).
        """
        G = self.rock_points
        n = np.cross(np.gradient(G, axis=0), np.gradient(G, axis=1))
        n /= np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-12)
        n[np.einsum("ijk,ijk->ij", n, self.rock_normals) < 0] *= -1
        return n

    @property
    def rock_areas(self) -> np.ndarray:
        """(ns, nx) area of the rock (or sprayed) surface each vertex stands for, across the design normal [m^2].

        The grid cell's area on the rock seen along the design line's normal: what a layer laid
        along that normal (``sprayed``, the deposition model's thickness) covers. Overbroken
        rock stands farther out than the design line, so it is larger than the design line's
        cell (large_overbreak: 16.0-16.2 m^2 per 0.8 m bay against 15.4); the rock's bumps under
        a cell do not add to it.
        """
        G = self.rock_points
        c = np.cross(np.gradient(G, self.rock_s, axis=0), np.gradient(G, self.rock_x, axis=1))
        cell = np.gradient(self.rock_s)[:, None] * np.gradient(self.rock_x)[None, :]
        return np.abs(np.einsum("ijk,ijk->ij", c, self.rock_normals)) * cell

    def design_line(self, spacing: float = 0.1, x: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Design line samples at world ``x``: (points (N, 3), inward normals (N, 3), s (N,)) [m]."""
        yz, nrm, s = self.profile.sample(spacing)
        return (np.c_[np.full(len(s), x), yz], np.c_[np.zeros(len(s)), nrm], s)

    def radial_offset(self, points_world: np.ndarray) -> np.ndarray:
        """Signed distance of points (N, 3) outside the design line [m] (< 0 inside)."""
        return self.profile.offset(np.asarray(points_world, float)[:, 1:])

    def bays(self) -> list[tuple[float, float]]:
        """X ranges [m] of the bays: bay k between arch k and arch k+1 (centre planes)."""
        return [(float(a), float(b)) for a, b in zip(self.arch_x[:-1], self.arch_x[1:], strict=True)]

    def material_mask(self, material: Material) -> np.ndarray:
        """(T,) bool: triangles of ``material``."""
        return self.materials == int(material)

    def sprayed(self, thickness: np.ndarray | Callable[[np.ndarray], np.ndarray]) -> Tunnel:
        """The tunnel after spraying ``thickness`` [m] of shotcrete onto the rock.

        Args:
            thickness: per rock vertex, shape (ns, nx) or (ns * nx,), or a function of rock
                points (N, 3) in ``world`` returning (N,); >= 0 (added to what is there).

        Returns:
            A new Tunnel whose rock vertices moved inward along the design normal by the
            thickness; triangles with any shotcrete (mean > 1 mm) are ``SHOTCRETE``.

        """
        ns, nx = self.rock_shape
        pts = self.rock_points.reshape(-1, 3)
        t = thickness(pts.copy()) if callable(thickness) else thickness
        t = np.asarray(t, float).reshape(-1)
        if t.shape != (ns * nx,):
            raise BadInput("thickness", f"expected {ns * nx} values (one per rock vertex, grid "
                           f"{ns} x {nx}), got {t.shape[0]}")
        if not np.all(np.isfinite(t)) or t.min() < 0:
            raise BadInput("thickness", "must be finite and >= 0 m")
        total = self.thickness.reshape(-1) + t
        nrm = self.rock_normals.reshape(-1, 3)
        verts = np.array(self.vertices)
        verts[: ns * nx] = pts + nrm * t[:, None]
        mats = np.array(self.materials)
        rock_tris = np.all(self.triangles < ns * nx, axis=1)
        covered = total[self.triangles[rock_tris]].mean(axis=1) > 1e-3
        sub = mats[rock_tris]
        sub[covered] = int(Material.SHOTCRETE)
        mats[rock_tris] = sub
        return Tunnel(_frozen(verts), self.triangles, _frozen(mats), self.instances, self.profile,
                      self.arch_x, self.rock_s, self.rock_x,
                      _frozen(self.rock_offset - t.reshape(ns, nx)), _frozen(total.reshape(ns, nx)),
                      self.length, self.flange_width, self.depth, self.clutter)

    def to_open3d(self):
        """An ``open3d.geometry.TriangleMesh`` of the whole tunnel (for viewing and export)."""
        import open3d as o3d

        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(self.vertices),
                                      o3d.utility.Vector3iVector(self.triangles))
        m.compute_triangle_normals()
        return m


def _face(profile: Profile, rock_end: np.ndarray, length: float, roughness: float,
          rng: np.random.Generator, start: int) -> tuple[np.ndarray, np.ndarray]:
    """The heading's face at x = length: rings from a centre point to the rock's last column."""
    rings = 8
    c = np.array([length, 0.0, 0.5 * max(p for p in rock_end[:, 2])])
    boundary = np.r_[rock_end, rock_end[:1]]  # close along the floor
    nb = len(boundary)
    t = np.linspace(0.0, 1.0, rings + 1)[1:]
    v = c + t[:, None, None] * (boundary[None, :, :] - c)  # (rings, nb, 3)
    bumps = roughness * np.clip(rng.standard_normal((rings - 1, nb)), -2, 2)
    v[:-1, :, 0] += bumps
    verts = np.concatenate([c[None], v.reshape(-1, 3)])
    i = np.arange(nb - 1)
    tris = [np.c_[np.zeros(nb - 1, int), 1 + i, 2 + i]]
    body = grid_triangles(rings, nb, 1)
    tris.append(body)
    return verts, np.concatenate(tris).astype(np.int32) + start


def _floor(profile: Profile, length: float, margin: float, nx: int,
           start: int) -> tuple[np.ndarray, np.ndarray]:
    yz, _ = profile.evaluate(np.array([0.0, profile.length]))
    y0, y1 = yz[0, 0] - margin, yz[1, 0] + margin
    ys = np.linspace(y0, y1, max(int(np.ceil((y1 - y0) / 0.5)), 1) + 1)
    xs = np.linspace(0.0, length, nx)
    Y, X = np.meshgrid(ys, xs, indexing="ij")
    verts = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    return verts, grid_triangles(len(ys), nx, start)


def build_tunnel(scene) -> Tunnel:
    """Build the tunnel mesh of a ``Scene`` (deterministic for its seed).

    Rock (design line + overbreak field + roughness), floor (z = 0), the face at x = length
    (``tunnel.face``), I-section steel arches at ``scene.arch_x`` and the enabled clutter.
    """
    tc, ac = scene.tunnel, scene.arches
    rng = np.random.default_rng(np.random.SeedSequence([int(scene.seed), 3]))
    profile = Profile(tc.profile, tc.width, tc.wall_height)
    rock = rock_grid(profile, tc.length, tc.grid, tc.overbreak, tc.roughness, rng)
    ns, nx = rock["offset"].shape
    V = [rock["points"].reshape(-1, 3)]
    T = [grid_triangles(ns, nx)]
    M = [np.full(len(T[0]), int(Material.ROCK), np.uint8)]
    labels = [np.full(len(T[0]), -1, np.int16)]
    n = len(V[0])

    def add(v, t, mat, inst=-1):
        nonlocal n
        V.append(v)
        T.append(t)  # already offset by n
        M.append(np.full(len(t), int(mat), np.uint8))
        labels.append(np.full(len(t), inst, np.int16))
        n += len(v)

    v, t = _floor(profile, tc.length, tc.overbreak + 0.3, nx, n)
    add(v, t, Material.FLOOR)
    if tc.face:
        v, t = _face(profile, rock["points"][:, -1, :], tc.length, tc.roughness, rng, n)
        add(v, t, Material.FACE)
    arch_x = np.array(scene.arch_x, float)
    for k, x in enumerate(arch_x):
        v, t = i_section(profile, float(x), ac.flange_width, ac.depth, ac.thickness,
                         min(tc.grid, 0.1))
        add(v, t + n, Material.ARCH, k)
    items = clutter_items(scene.clutter, profile, tc.length, ac.depth)
    if items:
        v, t, m = clutter_mesh(items)
        V.append(v)
        T.append(t + n)
        M.append(m)
        labels.append(np.full(len(t), -1, np.int16))
        n += len(v)
    tunnel = Tunnel(
        _frozen(np.concatenate(V)), _frozen(np.concatenate(T).astype(np.int32)),
        _frozen(np.concatenate(M)), _frozen(np.concatenate(labels)), profile, _frozen(arch_x),
        _frozen(rock["s"]), _frozen(rock["x"]), _frozen(rock["offset"]),
        _frozen(np.zeros_like(rock["offset"])), float(tc.length), float(ac.flange_width),
        float(ac.depth), tuple(items))
    tunnel.validate()
    return tunnel
