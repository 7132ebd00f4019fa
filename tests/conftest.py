"""Shared fixtures: the repository root, shared/ beside it, robots loaded once."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"
ROBETARME_URDF = SHARED / "data/real/robetarme_shotcrete_urdf/urdf/robetarme_shot.urdf"


@pytest.fixture(scope="session")
def boom():
    from kinematics import load_robot

    return load_robot()


@pytest.fixture(scope="session")
def robetarme():
    from kinematics import load_robot

    assert ROBETARME_URDF.is_file(), f"shared data missing: {ROBETARME_URDF}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_robot(ROBETARME_URDF, tool="shotcrete_base_link")


@pytest.fixture(scope="session")
def boom_ik(boom):
    from kinematics import NozzleIK

    return NozzleIK(boom)


@pytest.fixture(scope="session")
def robetarme_ik(robetarme):
    from kinematics import NozzleIK

    return NozzleIK(robetarme)
