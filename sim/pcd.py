"""PCD files (binary) with fields x y z intensity ring, as the capture folder stores LiDAR frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["pcd_bytes", "read_pcd"]

_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2")])


def pcd_bytes(points: np.ndarray, intensity: np.ndarray, ring: np.ndarray) -> bytes:
    """A binary PCD v0.7: x y z intensity (float32) and ring (uint16), unorganised."""
    n = len(points)
    rec = np.empty(n, _DTYPE)
    rec["x"], rec["y"], rec["z"] = (np.asarray(points, np.float32)[:, i] for i in range(3))
    rec["intensity"] = intensity
    rec["ring"] = ring
    header = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
              "FIELDS x y z intensity ring\nSIZE 4 4 4 4 2\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n"
              f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n")
    return header.encode("ascii") + rec.tobytes()


def read_pcd(path: str | Path | bytes) -> dict[str, np.ndarray]:
    """Fields of a binary (or ascii) PCD as arrays: ``{"x": ..., "ring": ...}``."""
    data = path if isinstance(path, bytes) else Path(path).read_bytes()
    name = "<bytes>" if isinstance(path, bytes) else str(path)
    head: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise BadInput(name, "PCD header without a DATA line")
        line = data[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        head[key.upper()] = vals
        if key.upper() == "DATA":
            break
    try:
        fields, sizes, types = head["FIELDS"], list(map(int, head["SIZE"])), head["TYPE"]
        n = int(head["POINTS"][0])
    except (KeyError, ValueError) as e:
        raise BadInput(name, f"PCD header incomplete: {e}") from e
    kind = {"F": "f", "U": "u", "I": "i"}
    dt = np.dtype([(f, f"<{kind[t]}{s}") for f, s, t in zip(fields, sizes, types, strict=True)])
    mode = head["DATA"][0]
    if mode == "binary":
        rec = np.frombuffer(data, dt, count=n, offset=pos)
    elif mode == "ascii":
        rows = np.loadtxt(data[pos:].decode().splitlines(), ndmin=2)
        return {f: rows[:, i].astype(dt[f]) for i, f in enumerate(fields)}
    else:
        raise BadInput(name, f"PCD DATA {mode} not supported here (binary or ascii)")
    return {f: np.array(rec[f]) for f in fields}
