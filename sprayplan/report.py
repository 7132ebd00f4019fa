"""``report.html``: one self-contained page for a finished run folder (no network at view time)."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["build_report", "write_report"]

_CSS = """body{font-family:system-ui,sans-serif;margin:24px;max-width:1200px;color:#222}
h1{font-size:22px}h2{font-size:18px;margin-top:28px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3}.l{text-align:left}.ok{color:#070}.bad{color:#a00}.small{color:#666;font-size:12px}
canvas{border:1px solid #ccc;background:#fcfcfc}"""

_VIEW3D = """(function(){const d=JSON.parse(document.getElementById('pts').textContent);
const c=document.getElementById('view3d'),g=c.getContext('2d');let yaw=-0.9,pitch=0.35,drag=null;
function draw(){g.clearRect(0,0,c.width,c.height);
const cy=Math.cos(yaw),sy=Math.sin(yaw),cp=Math.cos(pitch),sp=Math.sin(pitch);
const s=c.height/11,ox=c.width/2,oy=c.height*0.62;
for(const layer of d){g.fillStyle=layer.color;for(let i=0;i<layer.p.length;i+=3){
const x=layer.p[i]-d[0].cx,y=layer.p[i+1],z=layer.p[i+2]-3.5;const u=cy*x-sy*y,v=sy*x+cy*y;const w=cp*z-sp*v;
g.fillRect(ox+u*s,oy-w*s,layer.r,layer.r);}}}
c.onmousedown=e=>{drag=[e.clientX,e.clientY]};window.onmouseup=()=>{drag=null};
c.onmousemove=e=>{if(!drag)return;yaw+=(e.clientX-drag[0])*0.01;pitch+=(e.clientY-drag[1])*0.01;drag=[e.clientX,e.clientY];draw()};
draw();})();"""


def _png_b64(img: np.ndarray) -> str:
    import cv2

    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise BadInput("report", "could not encode an image")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def _heatmap(T: np.ndarray, lo: float, hi: float, scale: int = 3, target: float | None = None) -> np.ndarray:
    """Colour map of a thickness grid (the profile along its rows, the foot at the bottom).

    With ``target``, the cells off +-10 % of it are outlined in black.
    """
    import cv2

    u = np.clip((np.nan_to_num(T, nan=lo) - lo) / max(hi - lo, 1e-9), 0, 1)
    img = cv2.applyColorMap((u * 255).astype(np.uint8), cv2.COLORMAP_JET)
    img[~np.isfinite(T)] = 200
    # x along the tunnel is short (a bay is 1 m) and the profile long: stretch x to at least 200 px
    sx = max(scale, int(np.ceil(200 / max(img.shape[1], 1))))
    size = (img.shape[1] * sx, img.shape[0] * scale)
    big = cv2.resize(img[::-1], size, interpolation=cv2.INTER_NEAREST)
    if target is not None:
        off = (np.isfinite(T) & (np.abs(T - target) > 0.1 * target)).astype(np.uint8)[::-1]
        m = cv2.resize(off, size, interpolation=cv2.INTER_NEAREST)
        big[(m > 0) & (cv2.erode(m, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE) == 0)] = 0
    return big


def _colorbar(lo: float, hi: float) -> str:
    import cv2

    bar = cv2.applyColorMap(np.tile(np.linspace(0, 255, 256).astype(np.uint8), (16, 1)), cv2.COLORMAP_JET)
    return (f'<div><span>{lo * 1e3:.0f} mm</span> <img src="{_png_b64(bar)}" width="256" height="16"> '
            f'<span>{hi * 1e3:.0f} mm</span></div>')


def _svg_series(t: np.ndarray, y: np.ndarray, lo: float, hi: float, title: str, unit: str,
                w: int = 560, h: int = 120) -> str:
    span = max(hi - lo, 1e-9)
    ymin, ymax = lo - 0.1 * span, hi + 0.1 * span
    k = max(len(t) // 1500, 1)
    tt, yy = t[::k], y[::k]
    X = (tt - tt[0]) / max(tt[-1] - tt[0], 1e-9) * (w - 50) + 45
    Y = h - 15 - (yy - ymin) / (ymax - ymin) * (h - 25)
    pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X, Y, strict=True))
    ylo = h - 15 - (lo - ymin) / (ymax - ymin) * (h - 25)
    yhi = h - 15 - (hi - ymin) / (ymax - ymin) * (h - 25)
    return (f'<svg width="{w}" height="{h}" xmlns="http://www.w3.org/2000/svg">'
            f'<text x="45" y="11" font-size="11">{html.escape(title)} [{unit}]</text>'
            f'<line x1="45" x2="{w - 5}" y1="{ylo:.1f}" y2="{ylo:.1f}" stroke="#d33" stroke-dasharray="4"/>'
            f'<line x1="45" x2="{w - 5}" y1="{yhi:.1f}" y2="{yhi:.1f}" stroke="#d33" stroke-dasharray="4"/>'
            f'<text x="2" y="{yhi + 4:.1f}" font-size="10">{hi:.2f}</text>'
            f'<text x="2" y="{ylo + 4:.1f}" font-size="10">{lo:.2f}</text>'
            f'<polyline fill="none" stroke="#246" stroke-width="1" points="{pts}"/></svg>')


def _leaned_text(leaned: list) -> str:
    """"1.50 m2 in 6 passes (2 down the wall)" for a bay report's ``leaned`` entries, or "-"."""
    if not leaned:
        return "-"
    down = sum(e.get("toward") == "down" for e in leaned)
    return (f"{sum(e['area_m2'] for e in leaned):.2f} m2 in {len(leaned)} passes"
            + (f" ({down} down the wall)" if down else ""))


def _rig_move_line(move: dict | None) -> str:
    """One paragraph on the rig move the plan asked for (metrics.json ``rig_move``), or nothing."""
    if not move:
        return ""
    lost = move.get("unreachable_m2", [])
    if move.get("moved"):
        return (f"<p>The plan from where the rig stood left {lost[0]:.2f} m2 unreachable; the rig moved "
                f"{move['shift_m']:+.1f} m along its x axis before spraying (base pose "
                f"{', '.join(f'{v:.2f}' for v in move['base_pose'])}), from where {lost[-1]:.2f} m2 is. "
                "Everything below is planned from there.</p>")
    return (f"<p>A rig move of {move['shift_m']:+.1f} m was tried and not made: "
            f"{html.escape(str(move.get('why_not', '')))} ({', '.join(f'{v:.2f}' for v in lost)} m2 unreachable).</p>")


def _profile_outliers(outliers: list[dict]) -> str:
    """A warning per bay whose fitted profile is off the job's median (``PlanResult.profile_outliers``)."""
    if not outliers:
        return ""
    items = "".join(f"<li>bay {o['area_id']}: its profile is {o['profile_length_m']:.2f} m, "
                    f"{100 * (o['ratio'] - 1):+.0f} % against the job's median {o['median_m']:.2f} m</li>"
                    for o in outliers)
    return ("<p class='bad'><b>Check before spraying:</b> the bays of one job share a cross-section, "
            "but these profiles differ from the others'. The scan may have taken an object (a duct, a "
            "machine) for rock there, or missed part of the bay; the plan sprays what was fitted.</p>"
            f"<ul>{items}</ul>")


def _table(rows: list[list], head: list[str], left: tuple[int, ...] = ()) -> str:
    """An HTML table of ``rows`` (escaped); the columns ``left`` (text) are aligned left."""
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td{' class=l' if j in left else ''}>{html.escape(str(c))}</td>"
                                 for j, c in enumerate(r)) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def _load(run: Path, name: str) -> dict:
    path = run / name
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise BadInput(path, "missing: is this a finished run folder (sprayplan demo --out DIR)?") from None
    except json.JSONDecodeError as e:
        raise BadInput(path, f"not JSON: {e}") from e


def _raw(title: str, obj) -> str:
    """Every figure of a metrics.json section, folded away below its table."""
    return (f"<details><summary>{html.escape(title)}</summary><pre>"
            + html.escape(json.dumps(obj, indent=1)) + "</pre></details>")


def _verifier(ver: dict, spray: dict) -> str:
    """The verifier's verdict: the joint limits and keep-off decide it; the nozzle geometry is reported."""
    limits_ok = ver.get("limits_ok", ver.get("ok"))
    vio = ver.get("violations", {})
    head = (f"<h2>Verifier: <span class='{'ok' if limits_ok else 'bad'}'>joint limits and keep-off "
            f"{'OK' if limits_ok else 'FAILED'}</span></h2>")
    limits = ("position", "velocity", "acceleration", "jerk", "consistency", "keep_off")
    n_lim = sum(int(vio.get(k, 0)) for k in limits)
    text = (f"<p>Joint positions, velocities, accelerations and jerks, and the nozzle's and boom's keep-off "
            f"distance from the scanned rock: {'no violation' if not n_lim else f'{n_lim} violations'}.")
    share = ver.get("geometry_violation_share")
    tol = ver.get("standoff_tol_m")
    keep = spray.get("keep_off")
    if share is not None:
        n = ver.get("spray_samples", 0)
        band = (f"{spray['standoff']:.2f} m +- {100 * tol:.0f} cm" if tol is not None and "standoff" in spray
                else "the standoff band")
        angle = f"{spray['max_angle_deg']:.0f} deg" if "max_angle_deg" in spray else "the angle limit"
        text += (f" The nozzle against {html.escape(str(ver.get('against', 'the surface')))}, on {n} spray "
                 f"samples: {vio.get('standoff', 0)} ({share['standoff']:.1%}) off {band}, "
                 f"{vio.get('angle', 0)} ({share['angle']:.1%}) over {angle} off its normal")
        if ver.get("leaned_share"):
            text += f"; {ver['leaned_share']:.1%} lie in planned leans, judged against their lean"
        text += (". The plan follows the perceived surface; where the rock differs from it (noise, what "
                 "the scans did not see), the jet meets it a little off. These are reported, not limits.")

    def worst(k: str, v: float) -> list[str]:
        """The worst value of check ``k`` in words, and its limit."""
        if k == "position":
            return [f"{abs(v):.1%} of the range {'inside' if v <= 0 else 'past'} a limit", "within the range"]
        if k in ("velocity", "acceleration", "jerk"):
            return [f"{v:.1%} of the limit", "100 %"]
        if k == "consistency":  # positions against the velocities' trapezoid rule
            return [f"{v:.1%} of the tolerance", "100 %"]
        if k == "standoff":
            return [f"{100 * v:.1f} cm off the standoff", f"+-{100 * tol:.0f} cm" if tol is not None else "-"]
        if k == "angle":
            return [f"{v:.1f} deg", f"{spray['max_angle_deg']:.0f} deg" if "max_angle_deg" in spray else "-"]
        if k == "angle_leaned":
            return [f"{v:.1f} deg", "the planned lean + the angle limit"]
        if k == "keep_off":
            return [f"{v:.2f} m clear" + (" or more" if keep is not None and v >= keep + 0.2 - 1e-9 else ""),
                    f"{keep:.2f} m" if keep is not None else "-"]
        return [f"{v:.4g}", "-"]

    vrows = [[k, vio.get(k, 0), *worst(k, v)] for k, v in ver.get("worst", {}).items()]
    return head + text + "</p>" + _table(vrows, ["check", "violations", "worst", "limit"])


def _perception(per: dict, spray: dict) -> str:
    """Perceived bays and captures against the simulator's truth, and every figure folded below."""
    q = per.get("quality", {})
    out = "<h2>Perception against simulator truth</h2>"
    err = q.get("arch_face_error_m", {})
    line = f"<p>Bays found: {q.get('bays_found', per.get('areas', '-'))} of {q.get('bays_true', '-')}"
    if err.get("median") is not None:
        line += (f"; each perceived arch plane lies {100 * err['median']:.1f} cm (median), at most "
                 f"{100 * err['max']:.1f} cm, from the nearest true arch middle")
    out += line + ".</p>"
    bays = q.get("bays")
    if bays:
        r = 2 * spray.get("sigma_ref", 0.15)

        def cm(errs) -> str:  # signed, and no "-0.0"
            return " / ".join(f"{round(100 * e, 1) + 0.0:+.1f}" for e in errs)

        rows = [[b["area"], "-" if b["bay"] is None else b["bay"], b["points"],
                 cm(b["arch_error_m"]) if "arch_error_m" in b else "-",
                 f"{b['rock_found']:.1%}" if "rock_found" in b else "-",
                 f"{b['points_off']:.1%}" if "points_off" in b else "-"] for b in bays]
        out += (f"<p>Per perceived bay: its planes' distance along the tunnel from the true arch middles, the "
                f"share of the true bay's rock within {100 * r:.0f} cm of a perceived point (the footprint "
                "the planner asks scan data in; the rest is planned on a bridged guess), and the share of "
                "its points that are not the bay's rock (farther than 15 cm from it, or over 10 cm into the "
                "next bay: the arch's flange, the floor, an obstacle, dust).</p>"
                + _table(rows, ["area", "true bay", "points", "arch planes' error cm (start / end)",
                                "true rock found", "points off the rock"]))
    caps = per.get("captures", [])
    if caps:
        seen = {c.get("image"): c.get("arches_in_view") for c in q.get("captures", [])}
        rows = [[c.get("id", i), c.get("image", "-"), c.get("points", "-"), c.get("in_image", "-"),
                 f"{c.get('arches', '-')}" + (f" / {seen[c.get('image')]}" if seen.get(c.get("image")) is not None
                                              else ""),
                 c.get("bays", "-"), "; ".join(c.get("notes") or []) or (c.get("reason") or "-")]
                for i, c in enumerate(caps)]
        out += ("<p>Per capture: the arches the camera's detector found in its image against those the image "
                "shows (truth; more found is a false one, which the scan may reject: see the notes).</p>"
                + _table(rows, ["capture", "image", "LiDAR points", "in the image", "arches found / in view",
                                "bays", "notes"], left=(1, 6)))
    return out + _raw("every perception figure (metrics.json perception)", per)


def _closed_loop(loop: dict) -> str:
    """The second scan, the measured thickness and the touch-up, in words; every figure folded below."""
    rows = []
    if "measured_points" in loop:
        med, p95 = loop.get("measured_median_error_mm", 0), loop.get("measured_p95_error_mm", 0)
        rows.append(["second scan", f"{loop['measured_points']} points of the bays with a thickness reading; "
                     f"against the simulated thickness the median error is {med:.0f} mm, the 95th percentile "
                     f"{p95:.0f} mm"])
    n = loop.get("touch_up_areas", 0)
    patch = (f"{n} thin patch(es), {1e3 * loop.get('deficit_m', 0.0):.0f} mm short (median)" if n
             else "no patch thinner than the target")
    if "patches_predicted_on_measured" in loop:
        a, b = loop["patches_predicted_on_measured"]
        patch += f"; the measured lining within +-10 %: {a:.1%}, with the patches {b:.1%} (predicted)"
    if loop.get("patches_rejected"):
        patch += f"; not sprayed: {loop['patches_rejected']}"
    if loop.get("touch_up_error"):
        patch += f"; not planned: {loop['touch_up_error']}"
    rows.append(["thin patches", patch])
    seams = loop.get("seam_passes")
    if seams is not None or loop.get("seam_error"):
        kept = [s for s in seams or [] if not s.get("dropped")]
        txt = (f"not planned: {loop['seam_error']}" if loop.get("seam_error")
               else f"{len(kept)} of {len(seams)} kept (table above)" if seams else "none needed")
        rows.append(["seam passes", txt])
    if loop.get("touch_up_time_s"):
        rows.append(["touch-up", f"{loop['touch_up_time_s']:.0f} s (trajectory_touch_up.json)"])
    else:
        rows.append(["touch-up", loop.get("touch_up_rejected", "none")])
    return ("<h2>Closed loop (second scan, measured thickness, touch-up)</h2>"
            "<p>What the lining is after it: the table at the top (\"after touch-up\").</p>"
            + _table(rows, ["step", "what it did"], left=(0, 1))
            + _raw("every closed-loop figure (metrics.json closed_loop)", loop))


def _with_touch_up(cov: dict, loop: dict, job_s: float) -> str:
    """The main job's time and efficiency, and the rig's with the touch-up the closed loop kept."""
    line = f"<p>The main job: {job_s:.0f} s, efficiency {cov['efficiency']:.3f}"
    after = cov.get("after_touch_up")
    if loop.get("touch_up_time_s") and after and "total_time_s" in after:
        line += (f". With the touch-up the closed loop kept (trajectory_touch_up.json, "
                 f"{loop['touch_up_time_s']:.0f} s): {after['total_time_s']:.0f} s, efficiency "
                 f"{after['efficiency']:.3f} against the same physical bound")
    return line + ".</p>"


def _interlock(lock: dict) -> str:
    """The spray interlock's verdict on the trajectory, and its figures."""
    if lock.get("stopped"):
        why = {"cone": "in the spray cone", "boom": "near the boom"}.get(lock.get("reason"), lock.get("reason"))
        txt = (f"The boom stops and the spray goes off at {lock.get('cut_time', 0):.1f} s of the trajectory "
               f"(a {lock.get('stop_duration', 0):.1f} s stop): person {lock.get('person')} "
               f"{html.escape(str(why))}, {lock.get('clearance', 0):.2f} m away "
               "(trajectory_interlocked.json is what the rig runs).")
    else:
        txt = "No stop: nobody came near the spray cone or the boom."
    seen = f"people seen: {lock.get('people_seen', 0)}, obstacles seen: {lock.get('obstacles_seen', 0)}"
    return (f"<h2>Safety: spray interlock</h2><p>{txt} ({seen}).</p>"
            + _raw("every interlock figure (metrics.json interlock)", lock))


def build_report(run_dir: str | Path) -> str:
    """The report page of a run folder as HTML text."""
    from kinematics.robot import load_robot
    from perception.io import read_ply
    from planner.trajectory import JointTrajectory

    run = Path(run_dir)
    metrics = _load(run, "metrics.json")
    cov = _load(run, "coverage.json")
    traj = JointTrajectory.from_json(_load(run, "trajectory.json"), str(run / "trajectory.json"))
    areas = _load(run, "spray_areas.json")
    ply = read_ply(run / "thickness.ply")
    thick = np.asarray(ply.fields["thickness"], float)
    target = float(cov["target_thickness"])
    parts = [f"<h1>sprayplan run: {html.escape(str(metrics.get('scene', '')))}</h1>",
             f"<p class='small'>run folder {html.escape(run.name)}; trajectory {traj.duration:.1f} s, "
             f"spray on {traj.spray_time:.1f} s; target {target * 1e3:.0f} mm</p>"]
    # summary per bay
    after = cov.get("after_touch_up", cov)
    rows = []
    for b, a in zip(cov["bays"], after["bays"], strict=True):
        rows.append([b["id"], f"{b['area_m2']:.2f}", f"{b['mean'] * 1e3:.1f}", f"{b['min'] * 1e3:.1f}",
                     f"{b['max'] * 1e3:.1f}", f"{b['within_10pct']:.1%}", f"{a['within_10pct']:.1%}",
                     f"{b['spray_time_s']:.0f}", f"{b['lower_bound_s']:.0f}"])
    parts.append("<h2>Thickness per bay</h2>" + _table(rows, ["bay", "area m2", "mean mm", "min mm", "max mm",
                 "within 10 %", "after touch-up", "spray s", "lower bound s"]))
    parts.append(f"<p>efficiency (lower bounds / trajectory time): {cov['efficiency']:.3f}</p>")
    # verifier
    parts.append(_verifier(metrics.get("verify", {}), metrics.get("spray", {})))
    # 3-D view
    robot = load_robot()
    spray_idx = np.flatnonzero(traj.spray_on)[::25]
    noz = np.array([robot.T_base_frame(traj.positions[k])[:3, 3] for k in spray_idx]).reshape(-1, 3)
    sub = ply.points[:: max(len(ply.points) // 6000, 1)]
    colors = ["#777", "#1a6", "#d62", "#26d", "#a3a"]
    layers = [{"color": "#bbb", "r": 1.5, "cx": float(np.mean([a["arch_x"][0] for a in areas["areas"]] or [10])),
               "p": np.round(sub, 2).ravel().tolist()}]
    for i, a in enumerate(areas["areas"]):
        pts = np.asarray(a["points"])[:: max(len(a["points"]) // 1500, 1)]
        layers.append({"color": colors[(i + 1) % len(colors)], "r": 2, "p": np.round(pts, 2).ravel().tolist()})
    layers.append({"color": "#000", "r": 2, "p": np.round(noz, 2).ravel().tolist()})
    parts.append("<h2>Tunnel section, spray areas and nozzle path (drag to rotate)</h2>"
                 "<canvas id='view3d' width='900' height='520'></canvas>"
                 f"<script id='pts' type='application/json'>{json.dumps(layers)}</script>"
                 f"<script>{_VIEW3D}</script><p class='small'>grey: rock surface; colours: perceived "
                 "spray areas; black: nozzle positions while spraying</p>")
    # thickness maps, unrolled along the profile
    grid = metrics.get("thickness_grid")
    if grid:
        T = thick.reshape(grid["ns"], grid["nx"])
        before = ply.fields.get("thickness_before_touch_up")  # older run folders: the final lining only
        T0 = None if before is None else np.asarray(before, float).reshape(T.shape)
        xs = np.asarray(grid["x"])
        lo, hi = 0.5 * target, 1.5 * target
        imgs = []
        for b, b0 in zip(after["bays"], cov["bays"], strict=True):
            m = (xs >= b["x_range"][0]) & (xs <= b["x_range"][1])
            maps = ([] if T0 is None else [(T0, f"before the touch-up, {b0['within_10pct']:.1%} within")]) \
                + [(T, f"{'after the touch-up, ' if T0 is not None else ''}{b['within_10pct']:.1%} within")]
            cells = "".join(f"<figure style='display:inline-block;margin:4px'><img src='"
                            f"{_png_b64(_heatmap(G[:, m], lo, hi, target=target))}'><figcaption class='small'>"
                            f"{html.escape(what)}</figcaption></figure>" for G, what in maps)
            imgs.append(f"<figure style='display:inline-block;vertical-align:top'>{cells}"
                        f"<figcaption>bay {b['id']}: x {b['x_range'][0]:.2f}-{b['x_range'][1]:.2f} m "
                        f"(horizontal), profile foot to foot (vertical)</figcaption></figure>")
        title = "before and after the touch-up" if T0 is not None else "after touch-up"
        parts.append(f"<h2>Thickness maps {title} (unrolled along the profile)</h2>" + _colorbar(lo, hi)
                     + "<p class='small'>outlined in black: off +-10 % of the target; grey: no rock cell</p>"
                     + "".join(imgs))
    # joints against limits
    t = traj.time_from_start
    svgs = []
    for j, name in enumerate(traj.joint_names):
        lim = traj.limits.get(name, {})
        lo, hi = lim.get("position", [traj.positions[:, j].min(), traj.positions[:, j].max()])
        svgs.append(_svg_series(t, traj.positions[:, j], lo, hi, f"{name} position", "rad or m"))
        v = lim.get("velocity", float(np.abs(traj.velocities[:, j]).max()))
        svgs.append(_svg_series(t, traj.velocities[:, j], -v, v, f"{name} velocity", "/s"))
    parts.append("<h2>Joints against their limits (dashed)</h2>" + "".join(svgs))
    # time budget
    plan = metrics.get("plan", {})
    trows = []
    bay_total = 0.0
    for b in plan.get("bays", []):
        bay_total += b["time_s"]
        n_det = b.get("detours", 0)
        trows.append([b["area_id"], f"{b['spray_time_s']:.0f}", f"{b['time_s'] - b['spray_time_s']:.0f}",
                      f"{n_det}, {b.get('detour_s', 0.0):.0f} s" if n_det else "-",
                      f"{b['lower_bound_s']:.0f}", f"{b['efficiency']:.3f}"])
    parts.append("<h2>Time budget</h2>" + _table(trows, ["bay", "spray s", "turnarounds and moves s",
                                                      "of the moves: detours round obstacles",
                                                      "physical bound s", "efficiency"])
                 + f"<p>transfers (approach, between bays, retreat): {traj.duration - bay_total:.0f} s</p>"
                 + _with_touch_up(cov, metrics.get("closed_loop", {}), traj.duration))
    # reachability
    rrows = []
    for b in plan.get("bays", []):
        leaned = b.get("leaned", [])
        unseen = b.get("unobserved_z") or []
        oot = b.get("out_of_tolerance") or []
        oot_txt = "-"
        if oot:
            z0, z1 = min(e["z_range"][0] for e in oot), max(e["z_range"][1] for e in oot)
            oot_txt = (f"{sum(e['samples'] for e in oot)} samples, {sum(e['area_m2'] for e in oot):.2f} m2 of passes "
                       f"(z {z0:.1f}-{z1:.1f} m)")
        rrows.append([b["area_id"], f"{b.get('unreachable_m2', 0):.2f}", len(b.get("unreachable", [])),
                      f"{b.get('max_angle_deg', 0):.1f}",
                      _leaned_text(leaned),
                      f"{b.get('unobserved_m2', 0):.2f}"
                      + (f" (z {unseen[0]:.1f}-{unseen[1]:.1f} m)" if unseen else ""),
                      oot_txt, b.get("suggestion", "") or "-"])
    parts.append("<h2>Reachability</h2>" + _rig_move_line(metrics.get("rig_move"))
                 + _table(rrows, ["bay", "unreachable m2", "passes cut", "max lean deg",
                                  "leaned beyond the angle limit", "planned on no scan data m2",
                                  "spray off out of tolerance", "suggestion"])
                 + _profile_outliers(plan.get("profile_outliers") or []))
    rescan = metrics.get("perception", {}).get("rescan")
    if rescan:
        srows = [[v["area_id"], f"{v['area_m2']:.2f}", ", ".join(f"{c:.2f}" for c in v["centre"]),
                  f"{v['z_range'][0]:.1f}-{v['z_range'][1]:.1f}",
                  ", ".join(f"{q:.3f}" for q in v["joints"]) if v.get("joints") else "no pose reaches it"]
                 for v in rescan.get("patches", [])]
        parts.append("<h2>Looked again before planning</h2><p>parts of the bays no scan point measured; one "
                     f"more capture aimed at each: {rescan.get('captures_before')} captures, then "
                     f"{rescan.get('captures')}; bays the new views added: "
                     f"{rescan.get('bays_added', 0)}</p>"
                     + _table(srows, ["bay", "unmeasured m2", "centre (base_link) m", "z m", "view joints"]))
    # perception quality and closed loop
    parts.append(_perception(metrics.get("perception", {}), metrics.get("spray", {})))
    loop = metrics.get("closed_loop", {})
    seams = loop.get("seam_passes", [])
    if seams:
        dropped = [s for s in seams if s.get("dropped")]
        if "seam_error" in loop:
            verdict = f"Not planned: {loop['seam_error']}"
        elif not dropped:
            verdict = "Kept in the touch-up."
        elif len(dropped) < len(seams):
            verdict = "Those not dropped are kept in the touch-up."
        else:
            verdict = "None kept: as planned, none would make its strip more even."

        def planned(s) -> str:  # older run folders have no planned prediction
            if s.get("dropped"):
                return "dropped: " + s["dropped"]
            return "" if s.get("planned_within_10pct") is None else f"{s['planned_within_10pct']:.0%}"

        srows = [[s["area"], f"{s['arch_x']:.2f}", f"{s['pass_x']:.2f}", f"{s['speed_m_s']:.3f}",
                  " / ".join(f"{v:.3f}" for v in s.get("foot_speeds_m_s", [s["speed_m_s"]] * 2)), f"{s['lack_mm']:.0f}",
                  "{:.0%} -> {:.0%}".format(*s["predicted_within_10pct"]), planned(s)] for s in seams]
        parts.append("<h2>Seam passes along the arches that end the job</h2>"
                     "<p>The strip behind such an arch's flange belongs to the end bay; the bays' passes "
                     "leave it thin and no scan sees it, so the deposition model says what it lacks, and "
                     "again from the trajectory planned for the passes (a pass the boom cannot run at its "
                     "speed lays more; one that would no longer even its strip is dropped). "
                     + verdict
                     + "</p>" + _table(srows, ["bay", "arch x m", "pass x m", "speed m/s", "at the feet m/s",
                                               "short at the middle mm", "strip within 10 % (predicted)",
                                               "as planned"]))
    blind = loop.get("thickness_unmeasured")
    if blind is not None and not any(u["area_m2"] > 0 for u in blind):
        parts.append("<h2>Thickness check: rock without a reading</h2><p>None: the second scan measured the "
                     "thickness over every bay's rock between the flanges.</p>")
    elif blind:
        brows = [[u["area"], f"{u['area_m2']:.2f}",
                  f"{u['z_range'][0]:.1f}-{u['z_range'][1]:.1f}" if u.get("z_range") else "-"] for u in blind]
        parts.append("<h2>Thickness check: rock without a reading</h2><p>The second scan measured no thickness "
                     "there (rock behind an obstacle, or unseen from every capture): neither the touch-up nor "
                     "this page knows how thick the lining is; check it by hand. The strips under the flanges "
                     "are left out (no scan sees them; the seam passes above cover them).</p>"
                     + _table(brows, ["bay", "unmeasured m2", "z m"]))
    parts.append(_closed_loop(loop))
    if metrics.get("interlock"):
        parts.append(_interlock(metrics["interlock"]))
    parts.append("<h2>Stage wall times</h2>" + _table([[k, f"{v:.2f}"] for k, v in metrics.get("stages_s", {}).items()],
                                                     ["stage", "s"]))
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>sprayplan report</title>"
            f"<style>{_CSS}</style></head><body>{''.join(parts)}</body></html>")


def write_report(run_dir: str | Path) -> Path:
    """Write ``report.html`` into the run folder (atomically); returns its path."""
    from sprayplan.io import write_text_atomic

    return write_text_atomic(Path(run_dir) / "report.html", build_report(run_dir))
