"""PLY point clouds (ascii and binary, any vertex properties): read, and write binary."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud

__all__ = ["encode_ply", "read_ply"]

_T = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
      "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
      "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_ply(path: str | Path) -> PointCloud:
    """Read the vertex element of a PLY file; x y z become points [m], other properties fields.

    Faces and other elements after the vertices are ignored.

    Raises:
        BadInput: not a PLY file, an unsupported format, or fewer vertices than the header says.

    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise BadInput(path, f"cannot read: {e.strerror}") from e
    if not raw.startswith(b"ply"):
        raise BadInput(path, "not a PLY file (no 'ply' magic)")
    end = raw.find(b"end_header")
    if end < 0:
        raise BadInput(path, "PLY header has no end_header (truncated?)")
    body_start = raw.index(b"\n", end) + 1
    lines = raw[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements, current = None, [], None
    for line in lines:
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "format":
            fmt = tok[1]
        elif tok[0] == "element":
            current = [tok[1], int(tok[2]), []]
            elements.append(current)
        elif tok[0] == "property" and current is not None:
            if tok[1] == "list":
                current[2].append((tok[-1], None))
            elif tok[1] in _T:
                current[2].append((tok[2], _T[tok[1]]))
            else:
                raise BadInput(path, f"PLY property type {tok[1]!r} unknown; known: {sorted(_T)}")
    if not elements or elements[0][0] != "vertex":
        raise BadInput(path, "PLY has no vertex element first")
    _, n, props = elements[0]
    if any(t is None for _, t in props):
        raise BadInput(path, "PLY vertex element with list properties is not supported")
    names = [p for p, _ in props]
    for axis in "xyz":
        if axis not in names:
            raise BadInput(path, f"PLY vertices have no property {axis!r}; have {names}")
    body = raw[body_start:]
    if fmt == "ascii":
        tok = body.split()
        if len(tok) < n * len(props):
            raise BadInput(path, f"truncated: {len(tok) // len(props)} of {n} vertices")
        try:
            vals = np.array(tok[:n * len(props)], dtype=np.float64).reshape(n, len(props))
        except ValueError as e:
            raise BadInput(path, f"ascii vertex data is not numeric: {e}") from e
        cols = {p: vals[:, i].astype(t) for i, (p, t) in enumerate(props)}
    elif fmt in ("binary_little_endian", "binary_big_endian"):
        order = "<" if fmt == "binary_little_endian" else ">"
        dt = np.dtype([(p, order + t) for p, t in props])
        if len(body) < n * dt.itemsize:
            raise BadInput(path, f"truncated: {len(body) // dt.itemsize} of {n} vertices")
        arr = np.frombuffer(body, dt, count=n)
        cols = {p: arr[p].astype(arr[p].dtype.newbyteorder("=")) for p in names}
    else:
        raise BadInput(path, f"PLY format {fmt!r} unknown")
    points = np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float64)
    return PointCloud(points, {k: v for k, v in cols.items() if k not in "xyz"})


def encode_ply(cloud: PointCloud, colors: np.ndarray | None = None) -> bytes:
    """Binary little-endian PLY of the points (float32), 1-D fields as properties, optional RGB.

    Args:
        cloud: points [m] and fields; float fields are written as ``float``.
        colors: optional (N, 3) uint8 ``red green blue``.

    """
    cols: list[tuple[str, np.ndarray]] = [(a, cloud.points[:, i].astype("<f4")) for i, a in enumerate("xyz")]
    for k, v in cloud.fields.items():
        if v.ndim == 1:
            cols.append((k, v.astype("<f4") if v.dtype.kind in "fb" else v.astype(v.dtype.newbyteorder("<"))))
    if colors is not None:
        c = np.asarray(colors, dtype=np.uint8)
        if c.shape != (len(cloud), 3):
            raise BadInput("colors", f"expected shape ({len(cloud)}, 3), got {c.shape}")
        cols += [("red", c[:, 0]), ("green", c[:, 1]), ("blue", c[:, 2])]
    inv = {v: k for k, v in _T.items() if k in ("char", "uchar", "short", "ushort", "int", "uint",
                                                   "float", "double")}
    dt = np.dtype([(n, a.dtype) for n, a in cols])
    arr = np.empty(len(cloud), dt)
    for n, a in cols:
        arr[n] = a
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(cloud)}"]
    head += [f"property {inv[a.dtype.str.lstrip('<|=')]} {n}" for n, a in cols]
    head.append("end_header")
    return ("\n".join(head) + "\n").encode("ascii") + arr.tobytes()
