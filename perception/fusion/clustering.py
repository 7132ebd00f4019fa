"""Euclidean clustering with a Kd-tree (seed 000, III.B.3).

The seed's queue algorithm (grow a cluster by adding every unprocessed point within d_th of
a point already in it) finds the connected components of the graph that joins points closer
than d_th. Here the Kd-tree (scipy's cKDTree) lists those pairs once and the components are
labelled in one sparse pass: the same clusters, without a Python loop per point.
"""

from __future__ import annotations

import numpy as np

__all__ = ["euclidean_clusters"]


def euclidean_clusters(points: np.ndarray, d_th: float, min_points: int = 1) -> np.ndarray:
    """Cluster labels (N,) of (N, 3) points [m]: 0 the largest cluster, 1 the next, ...

    d_th: radius threshold [m] (points closer than d_th are in one cluster); clusters with
    fewer than ``min_points`` points get -1.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=float)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=int)
    pairs = cKDTree(pts).query_pairs(d_th, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp)
    order = np.argsort(-sizes, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    labels = rank[comp]
    labels[sizes[comp] < min_points] = -1
    return labels
