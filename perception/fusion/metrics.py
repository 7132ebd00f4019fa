"""Seed 000's overlap (eq. 5) and precision of found spray-area points against truth."""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput

__all__ = ["overlap_precision"]


def overlap_precision(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(overlap, precision) of boolean masks over the same scan points.

    overlap = TN / (TN + FN) as the seed writes it: TN the true bay points that were found, FN
    the true bay points that were not (the share of the bay found; recall in other words);
    precision: the share of the found points that belong to the bay. NaN where undefined.
    """
    f = np.asarray(found, dtype=bool)
    t = np.asarray(truth, dtype=bool)
    if f.shape != t.shape:
        raise BadInput("masks", f"found {f.shape} and truth {t.shape} must have one shape")
    hit = np.count_nonzero(f & t)
    nt, nf = np.count_nonzero(t), np.count_nonzero(f)
    return (hit / nt if nt else float("nan"), hit / nf if nf else float("nan"))
