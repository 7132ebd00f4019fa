"""The main job end to end, and its figures recomputed independently from the files alone."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import REPO


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "run"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "demo", "--out", str(out)], cwd=REPO,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out


@pytest.mark.slow
def test_demo_writes_every_file(run_dir):
    for name in ("spray_areas.json", "trajectory.json", "coverage.json", "metrics.json", "thickness.ply",
                 "report.html", "capture/captures.json"):
        assert (run_dir / name).is_file(), name
    m = json.loads((run_dir / "metrics.json").read_text())
    assert set(m["stages_s"]) >= {"simulate", "perceive", "plan", "verify", "coverage", "closed loop"}
    # the measured patches are kept or not on the second scan and the model alone: the measured
    # lining's share within +-10 % before and with them, and the rule (2 points or more)
    from sprayplan.pipeline import PATCH_MIN_GAIN

    loop = m["closed_loop"]
    if loop.get("touch_up_areas"):
        before_m, after_m = loop["patches_predicted_on_measured"]
        assert 0 <= before_m <= 1 and 0 <= after_m <= 1
        assert ("patches_rejected" in loop) == (after_m < before_m + PATCH_MIN_GAIN)
    # the rock the thickness check has no reading of, per bay (the default scene: none, its look
    # again sees the far crown), never more than the bay
    blind = loop["thickness_unmeasured"]
    bays_planned = m["plan"]["bays"]
    assert [u["area"] for u in blind] == [b["area_id"] for b in bays_planned]
    for u, b in zip(blind, bays_planned, strict=True):
        assert 0.0 <= u["area_m2"] <= b["area_m2"]
        assert (u["z_range"] is None) == (u["area_m2"] == 0.0)
    # a touch-up the closed loop keeps is written for the rig to run; none, no file
    kept = bool(m["closed_loop"].get("touch_up_time_s"))
    assert (run_dir / "trajectory_touch_up.json").is_file() == kept
    if kept:
        from planner import JointTrajectory

        t2 = JointTrajectory.from_json(json.loads((run_dir / "trajectory_touch_up.json").read_text()))
        assert t2.duration == pytest.approx(m["closed_loop"]["touch_up_time_s"])
    v = m["verify"]
    assert v["limits_ok"]  # joint limits (finite differences) and keep-off: no violation
    for k in ("position", "velocity", "acceleration", "jerk", "keep_off"):
        assert v["violations"][k] == 0, k
    # against the true rock, the nozzle follows the perceived (noisy) surface: a regression guard
    # (measured 5.7 % and 13.1 %, most at the crown of the far bay, which the LiDAR barely sees)
    assert v["geometry_violation_share"]["standoff"] < 0.08
    assert v["geometry_violation_share"]["angle"] < 0.2
    areas = json.loads((run_dir / "spray_areas.json").read_text())
    assert areas["frame"] == "base_link" and len(areas["areas"]) == 3  # all 3 bays
    # no floor in a bay: the look-again view's one ring across a wall's foot and the floor had
    # put 29 floor points (their normals along the tunnel) into bay 0 and its profile 0.4 m
    # along the floor (measured: 4.00 m from the axis; the walls' feet stand at 4.27-4.33 m)
    for a in areas["areas"]:
        P = np.array(a["points"])
        assert np.abs(P[P[:, 2] < 0.1, 1]).min() > 4.2, a["id"]
    # the lining before any touch-up: the target, 90 % of each bay within +-10 % (measured
    # 90.5 %, 99.6 %, 91.1 % with seam_embed_factor 1.15; 92.9 / 99.1 / 93.1 % at 1.4, whose plan
    # missed the efficiency below)
    cov = json.loads((run_dir / "coverage.json").read_text())
    assert [b["within_10pct"] >= 0.9 for b in cov["bays"]] == [True] * 3, cov["bays"]
    # and after it at least 95 %: the seam passes along the job's two end arches fill the strip
    # behind their flanges, which the comb's edge leaves at two thirds of the target and no
    # scan measures (measured 97.3 / 99.0 / 96.9 %; without them 90.5 / 99.0 / 90.2 %)
    after = cov["after_touch_up"]["bays"]
    assert [b["within_10pct"] >= 0.95 for b in after] == [True] * 3, after
    seams = m["closed_loop"]["seam_passes"]
    assert sorted(round(s["arch_x"]) for s in seams) == [9, 12]  # base_link x of the end arches
    assert all(s["predicted_within_10pct"][1] > s["predicted_within_10pct"][0] + 0.1 for s in seams), seams
    # issue 7's spray efficiency per bay on the default scene, at least 0.90 (measured 0.910 /
    # 0.946 / 0.906; 0.893 / 0.949 / 0.891 at seam_embed_factor 1.4), and issue 8's for the job
    assert [b["efficiency"] >= 0.9 for b in m["plan"]["bays"]] == [True] * 3, m["plan"]["bays"]
    assert cov["efficiency"] >= 0.9
    # the far bay's crown, which the default sweep's rings barely reach, was looked at again
    # before planning: nothing of any bay is planned on no data, and the nozzle keeps its
    # standoff on the true rock there (off the band: 0.1 % of samples; 1.9 % without the look,
    # nearly all at that crown)
    rescan = m["perception"]["rescan"]
    assert rescan["captures"] == rescan["captures_before"] + 1 and rescan["patches"][0]["area_id"] == 2
    assert [b["unobserved_m2"] for b in m["plan"]["bays"]] == [0.0] * 3
    assert v["geometry_violation_share"]["standoff"] < 0.01
    # each bay's area is the rock's between its arches: the design line's (bay width times the
    # profile's length) and the little more that its 0.1 m of overbreak stands out
    prof = m["thickness_grid"]["s"][-1] - m["thickness_grid"]["s"][0]
    for b in cov["bays"]:
        design = (b["x_range"][1] - b["x_range"][0]) * prof
        assert design < b["area_m2"] < 1.02 * design
    html = (run_dir / "report.html").read_text()
    assert "<canvas" in html and "http://" not in html.replace("http://www.w3.org/2000/svg", "")
    assert "Looked again before planning" in html  # the rescan's patches and view joints
    assert "Seam passes along the arches that end the job" in html and "Kept in the touch-up." in html
    assert "<th>as planned</th>" in html
    for sp in m["closed_loop"]["seam_passes"]:  # each foot's speed, the pass's own where it needs none
        assert len(sp["foot_speeds_m_s"]) == 2 and sp["foot_m"] > 0
        assert all(0.05 <= v <= 0.7 for v in sp["foot_speeds_m_s"])
        assert " / ".join(f"{v:.3f}" for v in sp["foot_speeds_m_s"]) in html
        # the strip predicted again from the trajectory planned for the passes, as good as chosen
        # (measured 0.9754 / 0.9875 against 0.9742 / 0.9877): none dropped
        assert sp["dropped"] is None and abs(sp["planned_within_10pct"] - sp["predicted_within_10pct"][1]) < 0.03
        assert f"{sp['planned_within_10pct']:.0%}" in html
    # the verifier's verdict is the joint limits and keep-off; the nozzle against the true rock is
    # reported as shares of the spray samples, not as a failure (the page said "FAILED" until the
    # eighteenth session, on every scene)
    assert "joint limits and keep-off OK" in html and "FAILED" not in html
    share = v["geometry_violation_share"]
    assert f"{v['violations']['standoff']} ({share['standoff']:.1%}) off 1.50 m +- 5 cm" in html
    assert f"{v['violations']['angle']} ({share['angle']:.1%}) over 10 deg" in html
    # perception against the truth, per bay (measured: planes within 0.4 cm, all of the rock
    # found, 0.1-0.2 % of the points off it), recomputed here: where each perceived plane meets
    # the line along x through the area's centroid, against the true arch (the default rig
    # stands at the world's origin, so base_link x is world x)
    truth = json.loads((run_dir / "capture" / "truth.json").read_text())
    assert truth["rig_pose"] == [0.0, 0.0, 0.0, 0.0]
    arches = [a_["x"] for a_ in truth["arches"]]
    q = m["perception"]["quality"]["bays"]
    assert [b["bay"] for b in q] == [b["area"] for b in q] == [0, 1, 2]
    for b, a in zip(q, areas["areas"], strict=True):
        c = np.mean(a["points"], axis=0)
        at = sorted(-(pl[3] + pl[1] * c[1] + pl[2] * c[2]) / pl[0] for pl in a["arch_planes"])
        assert b["arch_error_m"] == pytest.approx([at[0] - arches[b["bay"]], at[1] - arches[b["bay"] + 1]], abs=1e-3)
        assert max(abs(e) for e in b["arch_error_m"]) < 0.01 and b["rock_found"] > 0.99 and b["points_off"] < 0.01
        assert f"<td>{b['points']}</td>" in html and f"{b['rock_found']:.1%}" in html
    assert "<th>true rock found</th>" in html and "<details><summary>every perception figure" in html
    assert "Thickness maps before and after the touch-up" in html
    # the time budget gives the rig's time with the touch-up too (measured: 2789 + 400 s, 0.806)
    tu = cov["after_touch_up"]
    assert tu["total_time_s"] == pytest.approx(m["plan"]["total_time_s"] + m["closed_loop"]["touch_up_time_s"], abs=0.1)
    assert f"{tu['total_time_s']:.0f} s, efficiency {tu['efficiency']:.3f} against the same physical bound" in html
    for b0, b1 in zip(cov["bays"], cov["after_touch_up"]["bays"], strict=True):
        assert f"before the touch-up, {b0['within_10pct']:.1%} within" in html
        assert f"after the touch-up, {b1['within_10pct']:.1%} within" in html
    found = [c["arches_found"] for c in m["perception"]["quality"]["captures"]]
    assert found == [c["arches"] for c in m["perception"]["captures"]]
    assert all(c["arches_in_view"] >= c["arches_found"] for c in m["perception"]["quality"]["captures"])


def _independent_thickness(G, pick, traj, Q, reb, sig_ref, so, reach=1):
    """The reference model by brute force over every spray sample of ``traj`` (a trajectory.json
    dict) at rock grid points ``pick``, the rock normal from the grid neighbours ``reach`` cells
    away, facing the tunnel centre."""
    ns, nx = G.shape[:2]
    P = G.reshape(-1, 3)
    noz = [_dh_nozzle(p["positions"]) for p in traj["points"] if p["spray_on"]]
    O = np.array([o for o, _ in noz])
    A = np.array([a for _, a in noz])
    out = np.zeros(len(pick))
    for i, k in enumerate(pick):
        r_, c_ = divmod(int(k), nx)
        t1 = G[min(r_ + reach, ns - 1), c_] - G[max(r_ - reach, 0), c_]
        t2 = G[r_, min(c_ + reach, nx - 1)] - G[r_, max(c_ - reach, 0)]
        n = np.cross(t1, t2)
        n /= np.linalg.norm(n)
        if n @ (np.array([P[k, 0], 0.0, 3.5]) - P[k]) < 0:
            n = -n
        v = P[k] - O
        d = np.einsum("ij,ij->i", v, A)
        ok = d > 0
        r2 = np.einsum("ij,ij->i", v, v) - d * d
        sg = sig_ref * np.maximum(d, 1e-9) / so
        cos_t = np.maximum(-(v @ n) / np.linalg.norm(v, axis=1), 0)
        rate = (1 - reb) * Q * np.exp(-r2 / (2 * sg * sg)) / (2 * np.pi * sg * sg) * cos_t
        out[i] = np.sum(rate[ok]) * traj["dt"]
    return out


def _dh_nozzle(q):
    """Nozzle pose in base_link by the facts file's DH table, written out again here."""
    rows = [(q[0], 0.505, -0.235, math.pi / 2), (q[1] + math.pi / 2, 0, 0.355, math.pi / 2),
            (0, q[2], 0, 0), (q[3], 0, -0.20098, math.pi / 2), (q[4], -0.00837, -0.345, -math.pi / 2),
            (0, 0.6928, 0, 0)]
    T = np.eye(4)
    T[:3, 3] = (2.0, 0.0, 1.6)
    for th, d, a, al in rows:
        ct, s, ca, sa = math.cos(th), math.sin(th), math.cos(al), math.sin(al)
        T = T @ np.array([[ct, -s * ca, s * sa, a * ct], [s, ct * ca, -ct * sa, a * s], [0, sa, ca, d], [0, 0, 0, 1]])
    return T[:3, 3], T[:3, 2]


@pytest.mark.slow
def test_coverage_agrees_with_an_independent_recomputation(run_dir):
    from perception.io import read_ply

    traj = json.loads((run_dir / "trajectory.json").read_text())
    sp = traj["spray"]
    ply = read_ply(run_dir / "thickness.ply")
    P = ply.points
    thick = np.asarray(ply.fields["thickness"], float)
    m = json.loads((run_dir / "metrics.json").read_text())
    grid = m["thickness_grid"]
    ns, nx = grid["ns"], grid["nx"]
    # coverage.json's first (before touch-up) figures come from trajectory.json alone; recompute
    # the thickness at 40 rock points of the middle bay by brute force over every spray sample.
    cov = json.loads((run_dir / "coverage.json").read_text())
    bay = cov["bays"][1]
    x = P[:, 0]
    mid = np.flatnonzero((x > bay["x_range"][0] + 0.2) & (x < bay["x_range"][1] - 0.2))
    rng = np.random.default_rng(7)
    pick = rng.choice(mid, 40, replace=False)
    G = P.reshape(ns, nx, 3)
    Q, reb, sig_ref, so = sp["flow_rate_m3_s"], sp["rebound"], sp["sigma_ref"], sp["standoff"]
    before = _independent_thickness(G, pick, traj, Q, reb, sig_ref, so)
    touch_file = run_dir / "trajectory_touch_up.json"
    # thickness.ply holds the final field: the first pass's, plus the touch-up the loop kept
    touch = json.loads(touch_file.read_text()) if touch_file.is_file() else None
    final = before + (_independent_thickness(G, pick, touch, Q, reb, sig_ref, so) if touch else 0.0)
    # the shipped model uses the design-profile normals and a 4-sigma reach; this one the rock
    # mesh's own normals and every sample: they agree closely, not bit for bit
    rel = np.abs(thick[pick] - final) / np.maximum(final, 5e-3)
    assert np.median(rel) < 0.03 and np.all(rel < 0.25), rel
    # the PLY also holds the main job's thickness alone, which the report's maps show before the
    # touch-up
    first = np.asarray(ply.fields["thickness_before_touch_up"], float)
    rel = np.abs(first[pick] - before) / np.maximum(before, 5e-3)
    assert np.median(rel) < 0.03 and np.all(rel < 0.25), rel
    if touch:
        # the strip along the job's first arch (the middle line of the rock grid there), which
        # the seam passes fill: thin after the job, within +-10 % after the touch-up, recomputed
        # from the two trajectory files alone (measured: 66.5 -> 91.7 mm median on the default demo
        # in the tenth session; the passes now lay the strip to the target, not its lower edge)
        x0 = cov["bays"][0]["x_range"][0]
        seam = rng.choice(np.flatnonzero((np.abs(x - x0) < 1e-3) & (P[:, 2] > 1.0)), 30, replace=False)
        t0 = _independent_thickness(G, seam, traj, Q, reb, sig_ref, so)
        t1 = t0 + _independent_thickness(G, seam, touch, Q, reb, sig_ref, so)
        T = cov["target_thickness"]
        assert np.median(t0) < 0.8 * T and abs(np.median(t1) - T) <= 0.1 * T, (np.median(t0), np.median(t1))
        assert np.median(np.abs(thick[seam] - t1) / t1) < 0.03
    # and the lower bound follows the documented formula from the bay's area
    assert bay["lower_bound_s"] == pytest.approx(bay["area_m2"] * cov["target_thickness"] / ((1 - reb) * Q), rel=1e-3)


@pytest.mark.slow
def test_report_loads_in_headless_chromium(run_dir, tmp_path):
    import shutil

    import cv2

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "chromium is installed by `make test` (Debian package chromium)"
    shot = tmp_path / "report.png"
    r = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr", "--v=0",
                        f"--screenshot={shot}", "--window-size=1200,2400", "--virtual-time-budget=5000",
                        (run_dir / "report.html").as_uri()], capture_output=True, text=True, timeout=180)
    assert shot.is_file(), r.stderr[-2000:]
    console = [ln for ln in r.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    assert not [ln for ln in console if "Error" in ln or "Uncaught" in ln], console
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[0] >= 2000
    assert img.std() > 20  # plots drawn, not a blank page


def _report_after(run_dir, tmp_path, edit, edit_files=None) -> str:
    """``sprayplan report`` on a copy of the demo's run whose metrics.json ``edit(m)`` changed (and
    whose files ``edit_files(run)`` did); the page."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(run_dir, run, ignore=shutil.ignore_patterns("capture"))
    m = json.loads((run / "metrics.json").read_text())
    edit(m)
    (run / "metrics.json").write_text(json.dumps(m))
    if edit_files is not None:
        edit_files(run)
    r = subprocess.run([sys.executable, "-m", "sprayplan", "report", str(run)], cwd=REPO, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return (run / "report.html").read_text()


def test_report_lists_what_the_planner_left_out_of_tolerance(run_dir, tmp_path):
    """`sprayplan report DIR` on a run whose plan turned the spray off on rough rock."""
    def edit(m):
        assert all(not b.get("out_of_tolerance") for b in m["plan"]["bays"])  # the default demo: option off
        m["plan"]["bays"][0]["out_of_tolerance"] = [{"kind": "line", "samples": 185, "area_m2": 0.1851,
                                                     "x_range": [9.1, 9.9], "z_range": [0.2, 1.3]}]

    page = _report_after(run_dir, tmp_path, edit)
    assert "spray off out of tolerance" in page and "185 samples, 0.19 m2 of passes (z 0.2-1.3 m)" in page


def test_report_shows_the_detours_and_the_leans_down_the_wall(run_dir, tmp_path):
    """`sprayplan report DIR` on a run whose plan went round an obstacle and leaned down behind it
    (the dusty scene's duct): the time budget counts the detours, reachability the leans down."""
    def edit(m):
        bay = m["plan"]["bays"][0]
        assert bay["detours"] == 0 and all(e["toward"] == "up" for e in bay["leaned"])  # default: no obstacle
        bay.update(detours=3, detour_s=9.4)
        bay["leaned"] = [{"kind": "line", "angle_deg": 30.0, "toward": "down", "area_m2": 0.375,
                          "x_range": [9.0, 10.0], "z_range": [6.0, 6.1]}] + bay["leaned"]

    page = _report_after(run_dir, tmp_path, edit)
    assert "detours round obstacles" in page and "<td>3, 9 s</td>" in page
    assert "(1 down the wall)" in page


def test_report_warns_of_a_bay_whose_profile_is_off_the_others(run_dir, tmp_path):
    """`sprayplan report DIR` on a run whose plan found one bay's profile 8 % longer than the
    others' (the dusty scene with seed 6: a duct's face taken for rock): the page says to check it.
    The default demo's bays agree (none listed), and a run from before the field has none either."""
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["plan"]["profile_outliers"] == []
    lengths = [b["profile_length_m"] for b in m["plan"]["bays"]]
    assert len(lengths) == 3 and max(lengths) / min(lengths) < 1.01

    def edit(m):
        m["plan"]["profile_outliers"] = [{"area_id": 1, "profile_length_m": 23.24, "median_m": 21.48,
                                          "ratio": 1.0819}]

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    page = _report_after(run_dir, tmp_path / "a", edit)
    assert "Check before spraying" in page
    assert "bay 1: its profile is 23.24 m, +8 % against the job's median 21.48 m" in page

    def older(m):
        del m["plan"]["profile_outliers"]

    assert "Check before spraying" not in _report_after(run_dir, tmp_path / "b", older)


def test_report_shows_the_rock_the_thickness_check_could_not_read(run_dir, tmp_path):
    """`sprayplan report DIR` on a run whose second scan left rock unmeasured (the dusty scene: 0.36
    m^2 behind its duct, z 6.0-6.5 m): the page says where, for a check by hand."""
    def edit(m):
        m["closed_loop"]["thickness_unmeasured"][-1] = {"area": 2, "area_m2": 0.36, "z_range": [6.04, 6.48]}

    page = _report_after(run_dir, tmp_path, edit)
    assert "Thickness check: rock without a reading" in page
    assert "<td>2</td><td>0.36</td><td>6.0-6.5</td>" in page


def test_report_names_a_seam_pass_dropped_as_planned_and_reads_older_runs(run_dir, tmp_path):
    """`sprayplan report DIR` on a run whose seam pass the boom would have run too slowly: the seam
    table says why it was dropped; a run folder from before the check (no such keys) still renders."""
    why = "the trajectory planned for it would leave 70% of its strip within +-10 % (67% without it)"

    def edit(m):
        sp = m["closed_loop"]["seam_passes"]
        assert len(sp) == 2 and all(s["dropped"] is None for s in sp)
        sp[0].update(dropped=why, planned_within_10pct=0.7)

    page = _report_after(run_dir, tmp_path, edit)
    assert f"<td>dropped: {why}</td>" in page and "Those not dropped are kept in the touch-up." in page

    def older(m):
        for s in m["closed_loop"]["seam_passes"]:
            del s["dropped"], s["planned_within_10pct"]

    page = _report_after(run_dir, tmp_path / "older", older)
    assert "Kept in the touch-up." in page and "dropped:" not in page


def test_report_says_when_the_joint_limits_fail_and_reads_runs_without_the_truth_tables(run_dir, tmp_path):
    """`sprayplan report DIR`: the verifier's verdict is the joint limits and keep-off; a run folder
    from before the perception table and the standoff band's record still renders."""
    def broken(m):
        m["verify"].update(limits_ok=False, ok=False)
        m["verify"]["violations"]["velocity"] = 12

    page = _report_after(run_dir, tmp_path, broken)
    assert "joint limits and keep-off FAILED" in page and "12 violations" in page

    def older(m):
        for k in ("bays", "captures"):
            del m["perception"]["quality"][k]
        del m["verify"]["standoff_tol_m"]

    def final_only(run):  # thickness.ply as it was until the eighteenth session
        from perception.io import read_ply
        from sprayplan.commands.coverage import write_thickness_ply

        ply = read_ply(run / "thickness.ply")
        write_thickness_ply(run / "thickness.ply", ply.points, np.asarray(ply.fields["thickness"], float))

    page = _report_after(run_dir, tmp_path / "older", older, final_only)
    assert "joint limits and keep-off OK" in page and "off the standoff band" in page
    assert "Bays found: 3 of 3" in page and "<th>true rock found</th>" not in page
    assert "Thickness maps after touch-up" in page and "before the touch-up," not in page


def _demo_of(name: str, out):
    """``sprayplan demo`` on the example scene ``name`` into ``out``; returns ``out``."""
    scene = REPO / f"sim/scenes/{name}.yaml"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "demo", "--scene", str(scene), "--out", str(out)],
                       cwd=REPO, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return out


@pytest.mark.slow
def test_demo_with_a_person_stops_the_spray(tmp_path):
    out = _demo_of("person_at_wall", tmp_path / "person")
    m = json.loads((out / "metrics.json").read_text())
    lock = m["interlock"]
    assert lock["people_seen"] >= 1 and lock["stopped"] and lock["clearance"] < 2.0
    cut = json.loads((out / "trajectory_interlocked.json").read_text())
    full = json.loads((out / "trajectory.json").read_text())
    assert cut["points"][-1]["time_from_start"] < full["points"][-1]["time_from_start"]
    assert not cut["points"][-1]["spray_on"] and max(abs(v) for v in cut["points"][-1]["velocities"]) < 1e-6
    assert "spray interlock" in (out / "report.html").read_text()


@pytest.mark.slow
def test_inclined_demo_looks_again_and_finds_every_bay(tmp_path):
    """The inclined sweep's images hold the second and third bays only. The second selection
    between the merged planes fills their lower walls with LiDAR points, but no camera saw them:
    the demo looks there again, and that view shows the first bay too (measured: 3 of 3 bays,
    90.1 / 99.8 / 91.6 % within +-10 %, efficiency 0.919, fifteenth session; without the look,
    0 % on the first)."""
    out = _demo_of("inclined", tmp_path / "inclined")
    m = json.loads((out / "metrics.json").read_text())
    p = m["perception"]
    assert p["quality"]["bays_found"] == p["quality"]["bays_true"] == 3
    assert p["rescan"]["bays_added"] >= 1 and p["rescan"]["captures"] > p["rescan"]["captures_before"]
    assert p["stage_times_s"]["reselect"] > 0
    within = [b["within_10pct"] for b in m["coverage"]["bays"]]
    assert len(within) == 3 and min(within) >= 0.90, within
    assert m["plan"]["efficiency"] >= 0.90


@pytest.mark.slow
def test_large_overbreak_demo_moves_the_rig_where_the_first_bay_is_reached(tmp_path):
    """The plan from where large_overbreak's rig stands leaves its first bay's lower walls out of
    the boom's reach (measured 1.22 m^2) and says they reach from 0.5 m back: the demo moves the
    rig there before spraying (0.03 m^2 left) and plans and sprays everything from there. Its
    files are then in the moved base_link: the thickness recomputed from trajectory.json (and
    the touch-up) alone agrees with thickness.ply, on the first bay, which the move serves
    (measured before / after the touch-up 86.2 / 93.7 % within +-10 %; tenth session, before the
    areas' normals were the rock's planes: 1.53 m^2 from 1.0 m back, 80.5 / 89.4 %)."""
    from perception.io import read_ply

    out = _demo_of("large_overbreak", tmp_path / "lo")
    assert (out / "report.html").is_file()
    m = json.loads((out / "metrics.json").read_text())
    move = m["rig_move"]
    assert move["moved"] and move["shift_m"] < 0
    before, after = move["unreachable_m2"]
    assert before > 1.0 and after <= 0.5 * before
    assert sum(b["unreachable_m2"] for b in m["plan"]["bays"]) == pytest.approx(after, abs=1e-3)
    # the perceived first arch where the moved rig sees it: the true one at world x 9.0
    x, y, _, yaw = move["base_pose"]
    areas = json.loads((out / "spray_areas.json").read_text())["areas"]
    first = min(areas, key=lambda a: a["arch_x"][0])
    assert abs(first["arch_x"][0] - ((9.0 - x) * math.cos(yaw) + (0.0 - y) * math.sin(yaw))) < 0.05
    cov = json.loads((out / "coverage.json").read_text())
    assert cov["bays"][0]["within_10pct"] >= 0.75 and cov["after_touch_up"]["bays"][0]["within_10pct"] >= 0.85
    traj = json.loads((out / "trajectory.json").read_text())
    sp = traj["spray"]
    ply = read_ply(out / "thickness.ply")
    P, thick = ply.points, np.asarray(ply.fields["thickness"], float)
    grid = m["thickness_grid"]
    G = P.reshape(grid["ns"], grid["nx"], 3)
    b0 = cov["bays"][0]
    ax = np.array([math.cos(yaw), -math.sin(yaw), 0.0])  # the tunnel axis in the moved base_link
    s = P @ ax
    pick = np.random.default_rng(3).choice(np.flatnonzero((s > b0["x_range"][0] + 0.15) & (s < b0["x_range"][1] - 0.15)
                                                          & (P[:, 2] > 0.5)), 40, replace=False)
    # the rock is rough here (5 cm): normals from neighbours 3 cells away stand nearer the
    # smooth ones the shipped model uses (measured: median 0.9 %, at most 8 % off; 1 cell: 4.0 /
    # 27 %; with the grid where the rig stood before the move: 1800 %)
    args = (sp["flow_rate_m3_s"], sp["rebound"], sp["sigma_ref"], sp["standoff"], 3)
    final = _independent_thickness(G, pick, traj, *args)
    touch = out / "trajectory_touch_up.json"
    if touch.is_file():
        final = final + _independent_thickness(G, pick, json.loads(touch.read_text()), *args)
    rel = np.abs(thick[pick] - final) / np.maximum(final, 5e-3)
    assert np.median(rel) < 0.03 and np.all(rel < 0.25), rel
    assert f"the rig moved {move['shift_m']:+.1f} m" in (out / "report.html").read_text()
