"""``simulate``: the captures of a scene, as records and as the capture folder of ARCHITECTURE.md."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from sim.materials import Material
from sim.pcd import pcd_bytes
from sim.sensors.camera import CameraImage
from sim.sensors.chessboard import Board, random_board_poses
from sim.sensors.lidar import LidarScan

__all__ = ["CaptureSet", "simulate", "write_capture_folder"]

CAPTURE_PERIOD = 2.0  # [s] between captures of the sweep (the boom moves between them)


@dataclass(frozen=True)
class CaptureSet:
    """Everything ``simulate`` produced.

    joints: (N, 5) capture poses; scans, images: one per capture; calib, captures, truth:
    the JSON/YAML documents of the folder (dicts); boards: calibration captures as
    (joints, scan, image, Board); files: relative path -> bytes of the whole folder.
    """

    joints: np.ndarray
    scans: list[LidarScan]
    images: list[CameraImage]
    calib: dict
    captures: dict
    truth: dict
    boards: list = field(default_factory=list)
    files: dict[str, bytes] = field(default_factory=dict)


def _png(img: np.ndarray) -> bytes:
    import cv2

    if img.ndim == 3:
        img = img[..., ::-1]  # RGB -> BGR for OpenCV
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:
        raise BadInput("image", "OpenCV could not encode the PNG")
    return buf.tobytes()


def _json(obj: object) -> bytes:
    import json

    return (json.dumps(obj, indent=1, allow_nan=False) + "\n").encode("utf-8")


def _mat(T: np.ndarray) -> list[list[float]]:
    return [[round(float(v), 12) + 0.0 for v in row] for row in np.asarray(T)]


def simulate(scene, out_dir: str | Path | None = None,
             progress: Callable[[Iterable, int, str], Iterable] | None = None,
             world=None) -> CaptureSet:
    """Take the captures of ``scene`` and (with ``out_dir``) write its capture folder.

    Args:
        scene: a ``Scene``, or what ``sim.load_scene`` takes (a YAML path, a dict, None).
        out_dir: the folder to write (atomically: built beside it, then swapped in; an
            existing folder is replaced only if it is a capture folder).
        progress: wraps the capture loop, ``progress(iterable, total, label)`` (e.g.
            ``sprayplan.progress.progress``).
        world: a prepared ``SimWorld`` to reuse (its tunnel may be a sprayed one).

    Returns:
        The ``CaptureSet``. Everything is checked before the first file is written.

    """
    from sim.scene import Scene, load_scene
    from sim.world import SimWorld

    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if out_dir is not None:
        _check_out(Path(out_dir))
    world = world or SimWorld(scene)
    joints = world.scan_joints()
    cal = scene.calibration
    board_qs = ([world.check_joints(q, f"calibration.joints[{i}]") for i, q in enumerate(cal.joints)]
                if cal.joints else [joints[len(joints) // 2]])
    wrap = progress or (lambda it, total, label: it)
    files: dict[str, bytes] = {}
    scans, images, entries, boxes, owners, masks, poses = [], [], [], {}, {}, {}, {}
    jobs = [("scan", k) for k in range(len(joints))] + [("board", k) for k in range(cal.boards)]
    w_board = ((cal.squares[0] - 1) * cal.square, (cal.squares[1] - 1) * cal.square)
    board_rng = world.rng(0, 9)
    board_poses = [random_board_poses(1, world.T_world(board_qs[k % len(board_qs)], "camera_optical"),
                                      cal.distance, w_board, board_rng)[0] for k in range(cal.boards)]
    board_entries, board_records = [], []
    T_lidar_camera = world.robot.T_a_b(joints[0], "lidar", "camera_optical")
    for kind, k in wrap(jobs, len(jobs), "simulate"):
        if kind == "scan":
            q = joints[k]
            scan, img = world.scan(q, k), world.image(q, k)
            scans.append(scan)
            images.append(img)
            lid, cam = f"lidar/{k:03d}.pcd", f"camera/{k:03d}.png"
            files[lid] = pcd_bytes(scan.points, scan.intensity, scan.ring)
            files[cam] = _png(img.image)
            mask = f"truth/{k:03d}_material.png"
            files[mask] = _png(img.material)
            entries.append({"id": k, "joints": [float(v) for v in q], "lidar": lid, "image": cam,
                            "time": k * CAPTURE_PERIOD})
            boxes[cam] = [[float(v) for v in b] for b in img.boxes]
            owners[cam] = [int(v) for v in img.box_arches]
            masks[cam] = mask
            poses[lid] = _mat(scan.T_world_lidar)
            poses[cam] = _mat(img.T_world_camera)
        else:
            board = Board(board_poses[k], cal.squares, cal.square)
            board_q = board_qs[k % len(board_qs)]
            cid = 1000 + k
            scan, img = world.scan(board_q, cid, (board,)), world.image(board_q, cid, (board,))
            lid, cam = f"calib/lidar/{k:03d}.pcd", f"calib/camera/{k:03d}.png"
            files[lid] = pcd_bytes(scan.points, scan.intensity, scan.ring)
            files[cam] = _png(img.image)
            T_wc, T_wl = img.T_world_camera, scan.T_world_lidar
            board_entries.append({
                "id": k, "joints": [float(v) for v in board_q], "lidar": lid, "image": cam,
                "T_camera_board": _mat(np.linalg.solve(T_wc, board.T_world_board)),
                "T_lidar_board": _mat(np.linalg.solve(T_wl, board.T_world_board)),
                "board_points_in_scan": int(np.sum(scan.material == int(Material.BOARD))),
            })
            board_records.append((board_q, scan, img, board))
    cam = world.camera
    calib = {"K": _mat(cam.K), "dist": [float(v) for v in cam.dist], "width": cam.width,
             "height": cam.height, "T_lidar_camera": _mat(T_lidar_camera)}
    rig_pose = [float(v) for v in scene.rig.base_pose]
    captures = {"joint_names": list(world.robot.joint_names), "rig_pose": rig_pose, "captures": entries}
    t = world.tunnel
    truth = {
        "rig_pose": rig_pose,
        "arches": [{"x": float(x), "flange_width": t.flange_width, "depth": t.depth} for x in t.arch_x],
        "bays": [{"id": i, "x_range": [a, b]} for i, (a, b) in enumerate(t.bays())],
        "boxes": boxes,
        "box_arches": owners,
        "masks": masks,
        "materials": {m.name.lower(): int(m) for m in Material},
        "poses": poses,
        "profile": {"kind": scene.tunnel.profile, "width": scene.tunnel.width,
                    "wall_height": scene.tunnel.wall_height},
        "seed": int(scene.seed),
    }
    files["calib.yaml"] = _calib_yaml(calib).encode("utf-8")
    files["captures.json"] = _json(captures)
    files["truth.json"] = _json(truth)
    if board_entries:
        files["calib/captures.json"] = _json({
            "joint_names": list(world.robot.joint_names),
            "board": {"squares": list(cal.squares), "inner_corners": [cal.squares[0] - 1, cal.squares[1] - 1],
                      "square": cal.square, "origin": "first inner corner; corners row by row"},
            "captures": board_entries})
    resolved = scene.replace(**{"rig.scan_joints": [[float(v) for v in q] for q in joints]})
    files["scene.yaml"] = (f"# scene resolved by sprayplan simulate from {scene.source}\n"
                           + resolved.to_yaml()).encode("utf-8")
    if out_dir is not None:
        write_capture_folder(files, Path(out_dir))
    return CaptureSet(np.array(joints), scans, images, calib, captures, truth, board_records, files)


def _calib_yaml(calib: dict) -> str:
    import yaml

    return yaml.safe_dump(calib, sort_keys=False, default_flow_style=None)


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise BadInput(out, "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "captures.json").is_file():
        raise BadInput(out, "exists, is not empty and is not a capture folder; choose another --out")


def write_capture_folder(files: dict[str, bytes], out: str | Path) -> Path:
    """Write ``files`` (relative path -> bytes) as folder ``out``, all or nothing.

    Built in a temporary folder beside it, then renamed into place (an old capture folder is replaced).
    """
    out = Path(out)
    _check_out(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        for rel, data in sorted(files.items()):
            p = tmp / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
            os.replace(out, old / "dir")
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
