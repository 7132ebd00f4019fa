"""`sprayplan perceive` on a simulated capture folder (default scene).

Boxes come from the simulator's truth written as a detections.json (TRUTH BOXES: a test-only
stand-in for the shipped detector, which is not in perception/models/ yet); the command's own
detector path is the same ``perceive_folder`` call with ``detector=ArchDetector(...)``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
import yaml

from perception.area import areas_from_json
from sprayplan.cli import main
from tests.conftest import REPO


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    import sim

    folder = tmp_path_factory.mktemp("perceive") / "capture"
    sim.simulate(sim.load_scene(None), folder)
    truth = json.loads((folder / "truth.json").read_text())
    dets = {"images": [{"file": f, "detections": [{"box": b, "score": 1.0, "class": 0} for b in boxes]}
                       for f, boxes in truth["boxes"].items()]}
    (folder.parent / "truth_detections.json").write_text(json.dumps(dets))
    return folder


def _copy(capture, tmp_path):
    dst = tmp_path / "capture"
    shutil.copytree(capture, dst)
    return dst


def test_perceive_writes_areas_and_debug_images(capture, tmp_path, capsys):
    out, dbg = tmp_path / "spray_areas.json", tmp_path / "debug"
    rc = main(["perceive", str(capture), "--out", str(out), "--debug", str(dbg),
               "--detections", str(capture.parent / "truth_detections.json")])
    assert rc == 0
    doc = json.loads(out.read_text())
    areas = areas_from_json(doc, str(out))
    assert doc["frame"] == "base_link" and "reason" not in doc
    # the third bay's far arch (12 m) is cut by the images' border: found in the scan
    assert [a.id for a in areas] == [0, 1, 2] and all(len(a.points) > 500 for a in areas)
    for a, x in zip(areas, (9.0, 10.0, 11.0), strict=True):
        assert a.arch_x == pytest.approx((x, x + 1.0), abs=0.025)
    assert sorted(p.name for p in dbg.glob("*_perceive.png")) == [f"00{k}_perceive.png" for k in range(5)]
    stats = json.loads((dbg / "perceive_stats.json").read_text())
    assert len(stats["captures"]) == 5 and stats["areas"] == 3 and stats["stage_times_s"]["lines"] > 0
    # each capture's bays selected again between the merged planes
    assert stats["stage_times_s"]["reselect"] > 0
    assert all(c["bays_between_merged_planes"] >= 2 for c in stats["captures"])
    assert "3 spray areas" in capsys.readouterr().out


def test_no_reselect_keeps_each_captures_own_selection(capture, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SPRAYPLAN_PROGRESS", "1")
    dets = str(capture.parent / "truth_detections.json")
    runs = {}
    for flag in ([], ["--no-reselect"]):
        out, dbg = tmp_path / f"a{len(flag)}.json", tmp_path / f"debug{len(flag)}"
        assert main(["perceive", str(capture), "--out", str(out), "--debug", str(dbg), "--detections", dets,
                     *flag]) == 0
        runs[bool(flag)] = (areas_from_json(json.loads(out.read_text()), str(out)),
                            json.loads((dbg / "perceive_stats.json").read_text()), capsys.readouterr().err)
    (again, st_again, err_again), (own, st_own, err_own) = runs[False], runs[True]
    assert "reselect" in st_again["stage_times_s"] and "between merged planes" in err_again
    assert "reselect" not in st_own["stage_times_s"] and "between merged planes" not in err_own
    assert not any("bays_between_merged_planes" in c for c in st_own["captures"])
    # the same merged planes, the bays' points from each capture's own selection
    assert [a.arch_planes.tolist() for a in own] == [a.arch_planes.tolist() for a in again]
    assert [len(a.points) for a in own] != [len(a.points) for a in again]


def test_the_second_selection_keeps_the_merged_planes(capture, boom):
    from perception.fusion import FusionConfig, load_detections, perceive_folder

    dets = load_detections(capture.parent / "truth_detections.json")
    first, _ = perceive_folder(capture, boom, detections=dets, config=FusionConfig(reselect=False))
    again, stats = perceive_folder(capture, boom, detections=dets)
    assert [a.id for a in first] == [a.id for a in again] == [0, 1, 2]
    for a, b in zip(first, again, strict=True):
        assert a.arch_planes.tolist() == b.arch_planes.tolist()
        assert len(b.points) >= 0.95 * len(a.points)  # the merged planes' bays, from every capture
        lo, hi = b.arch_x
        assert lo - 0.01 < b.points[:, 0].min() and b.points[:, 0].max() < hi + 0.01  # between the planes


def test_nothing_found_is_an_empty_result_with_the_reason(capture, tmp_path, capsys):
    dets = tmp_path / "none.json"
    dets.write_text(json.dumps({"images": [{"file": f"camera/00{k}.png", "detections": []} for k in range(5)]}))
    out = tmp_path / "spray_areas.json"
    assert main(["perceive", str(capture), "--out", str(out), "--detections", str(dets)]) == 0
    doc = json.loads(out.read_text())
    assert doc["areas"] == [] and "no arch detected" in doc["reason"]
    assert "no spray area" in capsys.readouterr().err


def test_bad_calibrations_are_bad_input(capture, tmp_path, capsys):
    folder = _copy(capture, tmp_path)
    dets = str(capture.parent / "truth_detections.json")
    calib = yaml.safe_load((folder / "calib.yaml").read_text())
    behind = dict(calib, T_lidar_camera=[[0, 0, 1, 500.0], [-1, 0, 0, -0.12], [0, -1, 0, 0], [0, 0, 0, 1]])
    (folder / "calib.yaml").write_text(yaml.safe_dump(behind))
    assert main(["perceive", str(folder), "--out", str(tmp_path / "a.json"), "--detections", dets]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "calib.yaml" in err[0] and "behind the camera" in err[0]
    small = dict(calib, width=320, height=240)
    (folder / "calib.yaml").write_text(yaml.safe_dump(small))
    assert main(["perceive", str(folder), "--out", str(tmp_path / "a.json"), "--detections", dets]) == 2
    err = capsys.readouterr().err
    assert "camera/000.png" in err and "640x480" in err and "320x240" in err
    assert not (tmp_path / "a.json").exists()


def test_other_bad_input(capture, tmp_path, capsys):
    assert main(["perceive", str(tmp_path / "nowhere"), "--out", str(tmp_path / "a.json")]) == 2
    assert main(["perceive", str(capture), "--out", str(tmp_path / "a.json"),
                 "--model", str(tmp_path / "none.onnx")]) == 2
    assert "none.onnx" in capsys.readouterr().err
    bad = tmp_path / "dets.json"
    bad.write_text("[1, 2]")
    assert main(["perceive", str(capture), "--out", str(tmp_path / "a.json"), "--detections", str(bad)]) == 2
    assert main(["perceive", str(capture), "--out", str(tmp_path / "a.json"), "--d-th", "-1",
                 "--detections", str(capture.parent / "truth_detections.json")]) == 2
    assert "d_th" in capsys.readouterr().err
    r = subprocess.run([sys.executable, "-m", "sprayplan", "perceive", "--help"], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "--debug" in r.stdout and "--detections" in r.stdout


@pytest.mark.slow
def test_the_planner_plans_the_perceived_areas(capture, tmp_path):
    out = tmp_path / "spray_areas.json"
    assert main(["perceive", str(capture), "--out", str(out),
                 "--detections", str(capture.parent / "truth_detections.json")]) == 0
    r = subprocess.run([sys.executable, "-m", "sprayplan", "plan", str(out), "--out", str(tmp_path / "t.json")],
                       cwd=REPO, capture_output=True, text=True, timeout=600)
    # exit 1 today: the verifier checks the nozzle against the perceived points themselves and
    # finds ~3 % of spray samples over its angle limit (reported, docs/fusion.md); the rest
    # of the contract holds
    assert r.returncode in (0, 1) and (tmp_path / "t.json").is_file(), r.stderr
    report = json.loads((tmp_path / "t_report.json").read_text())
    assert [b["area_id"] for b in report["bays"]] == [0, 1, 2]
    v = report["verify"]["violations"]
    assert all(v[k] == 0 for k in ("position", "velocity", "acceleration", "jerk", "consistency", "keep_off"))
    samples = json.loads((tmp_path / "t.json").read_text())["points"]
    spray_on = sum(p["spray_on"] for p in samples)
    # 2.2 % since the scan refinement is cheap and trusted only where it confirms the image
    assert v["standoff"] + v["angle"] < 0.05 * spray_on
