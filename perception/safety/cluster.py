"""Density clustering of radar points seen from above (seed 001 section 4.4).

The seed orders the points with OPTICS and cuts the reachability plot at a density threshold;
a cut at a fixed ``eps`` gives the same clusters as DBSCAN at that ``eps``, which is what this
is (scipy KD-tree, connected components of core points). Points are clustered in the x-y plane
(the seed's top-down view), so a person's returns at any height fall in one cluster.
"""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput

__all__ = ["dbscan"]


def dbscan(points: np.ndarray, eps: float = 0.35, min_points: int = 4) -> np.ndarray:
    """Cluster labels (N,) int: 0..K-1 by decreasing size, -1 noise.

    Args:
        points: (N, 2) or (N, 3) coordinates [m] (only the first two are used).
        eps: neighbourhood radius [m]; min_points: neighbours (self included) of a core point.

    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] < 2:
        raise BadInput("points", f"expected (N, 2) or (N, 3), got {p.shape}")
    if not eps > 0 or min_points < 1:
        raise BadInput("dbscan", f"need eps > 0 m and min_points >= 1, got {eps}, {min_points}")
    n = len(p)
    if n == 0:
        return np.zeros(0, int)
    xy = p[:, :2]
    tree = cKDTree(xy)
    pairs = tree.query_pairs(eps, output_type="ndarray")
    count = np.ones(n, int)
    np.add.at(count, pairs.ravel(), 1)
    core = count >= min_points
    both = pairs[core[pairs[:, 0]] & core[pairs[:, 1]]]
    g = coo_matrix((np.ones(len(both)), (both[:, 0], both[:, 1])), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    labels = np.where(core, comp, -1)
    # border points join the cluster of a core neighbour
    border = np.flatnonzero(~core)
    if len(border) and core.any():
        d, j = cKDTree(xy[core]).query(xy[border], distance_upper_bound=eps)
        ok = np.isfinite(d)
        labels[border[ok]] = comp[np.flatnonzero(core)[j[ok]]]
    uniq, inv, cnt = np.unique(labels, return_inverse=True, return_counts=True)
    order = [u for _, u in sorted(((-c, u) for u, c in zip(uniq, cnt, strict=True) if u >= 0))]
    remap = {u: i for i, u in enumerate(order)}
    return np.array([remap.get(u, -1) for u in uniq])[inv]
