"""Euclidean clustering with a Kd-tree (seed 000, III.B.3).

The seed's queue algorithm (grow a cluster by adding every unprocessed point within d_th of
a point already in it) finds the connected components of the graph that joins points closer
than d_th. Here the Kd-tree (scipy's cKDTree) lists those pairs once and the components are
labelled by union-find on arrays: the same clusters, without a Python loop per point.
"""

from __future__ import annotations

import numpy as np

__all__ = ["components", "euclidean_clusters", "ranked_labels"]


def components(n: int, pairs: np.ndarray) -> np.ndarray:
    """Connected-component labels (n,) of the graph on n nodes with (E, 2) index ``pairs`` as edges.

    Components are numbered by their lowest node (as scipy's ``connected_components`` numbers
    them). Union-find on arrays: each round hooks the larger root of every edge whose ends have
    different roots onto the smaller one, then compresses the paths; a few rounds on point sets,
    without the sparse-matrix conversions that dominate scipy's call on a few hundred nodes.
    """
    parent = np.arange(n)
    u, v = (np.asarray(pairs, dtype=np.int64).reshape(-1, 2).T if len(pairs) else (np.zeros(0, np.int64),) * 2)
    while True:
        pu, pv = parent[u], parent[v]
        diff = pu != pv
        if not diff.any():
            break
        u, v, pu, pv = u[diff], v[diff], pu[diff], pv[diff]  # edges inside one tree stay so
        np.minimum.at(parent, np.maximum(pu, pv), np.minimum(pu, pv))
        while True:  # parent[x] <= x: the chains end at each tree's lowest node
            pp = parent[parent]
            if np.array_equal(pp, parent):
                break
            parent = pp
    return np.unique(parent, return_inverse=True)[1].reshape(-1)


def ranked_labels(comp: np.ndarray, min_points: int = 1) -> np.ndarray:
    """Component labels renumbered by size: 0 the largest, ...; components under ``min_points``: -1."""
    sizes = np.bincount(comp)
    order = np.argsort(-sizes, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    labels = rank[comp]
    labels[sizes[comp] < min_points] = -1
    return labels


def euclidean_clusters(points: np.ndarray, d_th: float, min_points: int = 1) -> np.ndarray:
    """Cluster labels (N,) of (N, 3) points [m]: 0 the largest cluster, 1 the next, ...

    d_th: radius threshold [m] (points closer than d_th are in one cluster); clusters with
    fewer than ``min_points`` points get -1.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=float)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=int)
    pairs = cKDTree(pts).query_pairs(d_th, output_type="ndarray")
    return ranked_labels(components(n, pairs), min_points)
