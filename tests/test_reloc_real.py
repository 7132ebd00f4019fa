"""Relocalization on real data: scans cut from the Jinchuan mine SLAM map at known poses, with noise."""

import math

import numpy as np
import pytest

from perception.reloc import RelocMap, cut_scan, relocalize
from tests.conftest import SHARED
from tests.tolerances import TOL

MINE = SHARED / "data/real/mine_pcr_jinchuan/2025-04-21-11-04-46.pcd"


@pytest.fixture(scope="module")
def mine():
    assert MINE.is_file(), f"shared data missing: {MINE}"
    return RelocMap.load(MINE)


def test_mine_map_has_free_space_along_the_drift(mine):
    c = mine.candidates
    assert len(c) > 50
    assert np.ptp(c[:, 0]) > 60  # the 130 m drift, not one spot


@pytest.mark.slow  # about 5 s of CPU; over 20 s of wall time on the shared machine
def test_scans_cut_from_the_mine_map_relocalise_or_say_not_localised(mine):
    rng = np.random.default_rng(2024)
    c = mine.candidates
    good = 0
    for _ in range(4):
        cc = c[rng.integers(len(c))]
        truth = np.r_[cc[:2] + rng.uniform(-0.4, 0.4, 2), cc[2], rng.uniform(-np.pi, np.pi)]
        pts, _ = cut_scan(mine.points, truth, rng, tree=mine.tree)
        assert len(pts) > 1000
        r = relocalize(pts, mine)
        err = math.hypot(r.x - truth[0], r.y - truth[1])
        dyaw = abs((r.yaw - truth[3] + math.pi) % (2 * math.pi) - math.pi)
        if r.localised:  # never a wrong confident pose
            assert err < TOL["reloc_within_m"], (truth, r)
            assert err < TOL["reloc_refined_m"] and math.degrees(dyaw) < TOL["reloc_refined_deg"]
            good += 1
    assert good >= 2
