"""`sprayplan plan` and `sprayplan verify` from the command line."""

import json
import subprocess
import sys

from perception.area import areas_to_json
from tests.conftest import REPO
from tests.planner_data import synth_bay


def sprayplan(*args):
    return subprocess.run([sys.executable, "-m", "sprayplan", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=600)


def test_plan_and_verify_a_bay(tmp_path):
    areas = tmp_path / "spray_areas.json"
    areas.write_text(json.dumps(areas_to_json([synth_bay(11.075, 11.925)])))
    out = tmp_path / "run" / "trajectory.json"
    r = sprayplan("plan", areas, "--out", out, "--csv", tmp_path / "t.csv", "--target-thickness", "0.05",
                  "--seam-embed-factor", "0.5", "--no-spray-turnarounds")
    assert r.returncode == 0, r.stderr + r.stdout
    assert "OK:" in r.stdout and "efficiency" in r.stdout
    traj = json.loads(out.read_text())
    assert traj["joint_names"] == ["slew", "lift", "telescope", "wrist_roll", "nozzle_tilt"]
    assert traj["dt"] <= 0.02 and traj["spray"]["standoff"] == 1.5
    assert traj["limits"]["telescope"]["position"] == [7.012, 15.012]
    report = json.loads((tmp_path / "run" / "trajectory_report.json").read_text())
    assert report["verify"]["ok"] and report["spray"]["target_thickness"] == 0.05
    assert report["spray"]["seam_embed_factor"] == 0.5 and report["spray"]["spray_turnarounds"] is False
    assert (tmp_path / "t.csv").read_text().startswith("time_from_start,slew_pos")
    r = sprayplan("verify", out)
    assert r.returncode == 0 and r.stdout.startswith("OK")
    # a tampered file: twice the speed on the same time grid
    for p in traj["points"]:
        p["time_from_start"] *= 1.0
    traj["dt"] = traj["dt"] / 2
    for k, p in enumerate(traj["points"]):
        p["time_from_start"] = k * traj["dt"]
    bad = tmp_path / "fast.json"
    bad.write_text(json.dumps(traj))
    r = sprayplan("verify", bad)
    assert r.returncode == 1 and r.stdout.startswith("FAILED")


def test_plan_writes_the_seam_passes_to_run_after_the_job(tmp_path):
    """Both arches of a one-bay job end it: the strip behind each flange gets a pass of its own."""
    areas = tmp_path / "spray_areas.json"
    areas.write_text(json.dumps(areas_to_json([synth_bay(11.075, 11.925)])))
    out, seams = tmp_path / "t.json", tmp_path / "seams.json"
    r = sprayplan("plan", areas, "--out", out, "--seam-passes", seams)
    assert r.returncode == 0, r.stderr + r.stdout
    assert r.stdout.count("seam pass along the arch") == 2
    report = json.loads((tmp_path / "t_report.json").read_text())["seam_passes"]
    assert [round(p["arch_x"], 2) for p in report["passes"]] == [11.0, 12.0]
    assert all(p["predicted_within_10pct"][1] > p["predicted_within_10pct"][0] for p in report["passes"])
    # and again from the trajectory planned for them: none dropped
    assert all(p["dropped"] is None and p["planned_within_10pct"] > p["predicted_within_10pct"][0] + 0.02
               for p in report["passes"])
    assert r.stdout.count("% as planned") == 2
    assert report["verify"]["ok"] and report["time_s"] > 0
    job, touch = json.loads(out.read_text()), json.loads(seams.read_text())
    assert touch["points"][0]["positions"] == job["points"][-1]["positions"]  # it starts where the job ends
    assert sprayplan("verify", seams).returncode == 0
    r = sprayplan("plan", areas, "--out", out, "--seam-passes", out)
    assert r.returncode == 2 and "--seam-passes" in r.stderr


def test_a_seam_plan_that_fails_keeps_the_jobs_plan(tmp_path, monkeypatch, capsys):
    """The job's trajectory and report are written; the seam passes' failure is said, exit 1."""
    import planner.seams
    from kinematics import SprayplanError
    from sprayplan.cli import main

    def fail(*a, **k):
        raise SprayplanError("no move to this pass keeps the boom off the surface")

    monkeypatch.setattr(planner.seams, "plan_seam_passes", fail)
    areas = tmp_path / "spray_areas.json"
    areas.write_text(json.dumps(areas_to_json([synth_bay(11.075, 11.925)])))
    out, seams = tmp_path / "t.json", tmp_path / "seams.json"
    assert main(["plan", str(areas), "--out", str(out), "--seam-passes", str(seams)]) == 1
    assert "seam passes: not planned: no move" in capsys.readouterr().out
    assert out.is_file() and not seams.exists()
    report = json.loads((tmp_path / "t_report.json").read_text())
    assert report["verify"]["ok"] and "no move" in report["seam_passes"]["error"]


def test_plan_bad_input(tmp_path):
    r = sprayplan("plan", tmp_path / "none.json", "--out", tmp_path / "t.json")
    assert r.returncode == 2 and "none.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    bad = tmp_path / "areas.json"
    bad.write_text('{"areas": [{"id": 0}]}')
    r = sprayplan("plan", bad, "--out", tmp_path / "t.json")
    assert r.returncode == 2 and "areas.json" in r.stderr
    assert not (tmp_path / "t.json").exists()  # nothing half-written
    r = sprayplan("plan", "--surface", tmp_path / "none.ply", "--out", tmp_path / "t.json")
    assert r.returncode == 2
    r = sprayplan("plan", bad, "--out", tmp_path / "t.json", "--dt", "0.5")
    assert r.returncode == 2 and "dt" in r.stderr
    r = sprayplan("plan", bad, "--out", tmp_path / "t.json", "--seam-embed-factor", "-1")
    assert r.returncode == 2 and "seam_embed_factor" in r.stderr
    r = sprayplan("plan", bad, "--out", tmp_path / "t.json", "--max-lean-deg", "85")
    assert r.returncode == 2 and "max_lean_deg" in r.stderr
    r = sprayplan("verify", bad)
    assert r.returncode == 2 and "trajectory" in r.stderr


def test_plan_names_the_pose_that_rescans_what_no_point_measures(tmp_path):
    """A bay with a crown patch missing from its scan: the plan says where, and which boom pose
    looks at it (the joints are in the report for the rig to drive to)."""
    import dataclasses

    import numpy as np

    from planner import fit_surface

    bay = synth_bay(11.075, 11.925)
    surf = fit_surface(bay.points, bay.normals, bay.arch_planes)
    keep = np.abs(surf.s_of_point - 0.5 * (surf.s_range[0] + surf.s_range[1])) > 1.5
    holed = dataclasses.replace(bay, points=bay.points[keep], normals=bay.normals[keep])
    areas = tmp_path / "spray_areas.json"
    areas.write_text(json.dumps(areas_to_json([holed])))
    out = tmp_path / "trajectory.json"
    r = sprayplan("plan", areas, "--out", out)
    assert r.returncode in (0, 1), r.stderr
    assert "planned on no scan data" in r.stdout and "rescan bay 0:" in r.stdout and "joints [" in r.stdout
    (view,) = json.loads((tmp_path / "trajectory_report.json").read_text())["rescan_views"]
    assert view["area_id"] == 0 and 1.9 < view["area_m2"] < 3.0 and len(view["joints"]) == 5
    assert view["z_range"][0] > 6.0  # the crown
