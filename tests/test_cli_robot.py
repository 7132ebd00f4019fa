"""The command-line path: `sprayplan robot` and `sprayplan demo`."""

import subprocess
import sys

from tests.conftest import REPO, ROBETARME_URDF


def sprayplan(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "sprayplan", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_robot_prints_model_and_table():
    r = sprayplan("robot", "--x", "4:12:4")
    assert r.returncode == 0, r.stderr
    for word in ("slew", "telescope", "prismatic", "camera_optical", "T_nozzle_lidar",
                 "reachability", "limits.yaml"):
        assert word in r.stdout
    rows = [ln.split() for ln in r.stdout.splitlines() if ln.strip().startswith(("4.0", "8.0", "12.0"))]
    assert [row[1] for row in rows] == ["0%", "50%", "100%"]


def test_robot_other_urdf():
    r = sprayplan("robot", "--urdf", ROBETARME_URDF, "--tool", "shotcrete_base_link", "--no-reach")
    assert r.returncode == 0, r.stderr
    assert "Joint_5" in r.stdout and "derived" in r.stdout


def test_robot_bad_input_exit_2(tmp_path):
    r = sprayplan("robot", "--urdf", tmp_path / "missing.urdf")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing.urdf" in lines[0]
    r = sprayplan("robot", "--tool", "tip", "--no-reach")
    assert r.returncode == 2 and "available frames" in r.stderr
    r = sprayplan("robot", "--x", "5:1:1")
    assert r.returncode == 2 and "--x" in r.stderr


def test_help():
    r = sprayplan("robot", "--help")
    assert r.returncode == 0 and "--urdf" in r.stdout and "reachability" in r.stdout


def test_example_runs():
    r = subprocess.run([sys.executable, str(REPO / "examples/kinematics_reach.py")], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "x = 8 m: 50% reachable" in r.stdout
