"""The seed's overlap and precision of perceived bays against simulator truth, pooled over captures.

Shared by tests/test_fusion.py and bench/perceive.py, so that the test and the bench measure
the same thing.
"""

import numpy as np


def pooled_scores(cs, results, whole_scan: bool = False) -> tuple[float, float]:
    """Pooled (overlap, precision) over every bay found.

    The seed's metric (default): truth = rock points of that bay in view, found = the bay's
    points in view. ``whole_scan``: truth = the bay's rock points anywhere in the scan, found =
    all the bay's points (ours reaches beyond the image).
    """
    from sim.materials import Material

    hit = n_true = n_found = 0
    for scan, r in zip(cs.scans, results, strict=True):
        pw = scan.points_world()
        rock = np.isin(scan.material, [Material.ROCK, Material.SHOTCRETE])
        if r.projection is None:  # fewer than two arches detected: nothing found, nothing claimed
            continue
        seen = np.zeros(len(pw), bool)
        seen[r.projection.index] = True
        if whole_scan:
            seen[:] = True
        for b in r.bays:
            x = np.median(pw[b.raw_index, 0])
            x0, x1 = min((t["x_range"] for t in cs.truth["bays"]), key=lambda t: abs(np.mean(t) - x))
            truth = rock & seen & (pw[:, 0] > x0) & (pw[:, 0] < x1)
            found = np.zeros(len(pw), bool)
            found[b.raw_index] = True
            found &= seen
            hit += np.count_nonzero(found & truth)
            n_true += truth.sum()
            n_found += found.sum()
    return hit / max(n_true, 1), hit / max(n_found, 1)
