"""PCD v0.7 files (ascii, binary, binary_compressed): read with every field, write binary.

Our own reader rather than Open3D's: Open3D's legacy reader drops extra fields (intensity,
ring, time), and on a corrupt file it prints a warning and returns an empty cloud instead of
failing; here every problem is a ``BadInput`` naming the file.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.io.lzf import lzf_decompress

__all__ = ["encode_pcd", "read_pcd"]

_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4",
          ("U", 8): "<u8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8"}
_NEEDED = ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "POINTS", "DATA")


def _header(raw: bytes, path: Path) -> tuple[dict[str, list[str]], int]:
    head: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise BadInput(path, "PCD header has no DATA line (truncated or not a PCD file)")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        head[key.upper()] = vals
        if key.upper() == "DATA":
            break
        if pos > 4096:
            raise BadInput(path, "no PCD header in the first 4 KiB (not a PCD file?)")
    missing = [k for k in _NEEDED if k not in head]
    if missing:
        raise BadInput(path, f"PCD header lacks {', '.join(missing)}")
    return head, pos


def _dtype(head: dict[str, list[str]], path: Path) -> np.dtype:
    names, sizes, types = head["FIELDS"], head["SIZE"], head["TYPE"]
    counts = head.get("COUNT", ["1"] * len(names))
    if not len(names) == len(sizes) == len(types) == len(counts):
        raise BadInput(path, f"PCD header: FIELDS/SIZE/TYPE/COUNT lengths differ "
                             f"({len(names)}, {len(sizes)}, {len(types)}, {len(counts)})")
    parts = []
    for i, (n, s, t, c) in enumerate(zip(names, sizes, types, counts, strict=True)):
        key = (t.upper(), int(s))
        if key not in _TYPES:
            raise BadInput(path, f"PCD field {n}: unsupported TYPE {t} SIZE {s}; "
                                 f"known: {sorted(_TYPES)}")
        name = n if n != "_" else f"_pad{i}"
        parts.append((name, _TYPES[key]) if int(c) == 1 else (name, _TYPES[key], (int(c),)))
    return np.dtype(parts)


def read_pcd(path: str | Path) -> PointCloud:
    """Read a PCD file (any of the three DATA encodings), keeping every field.

    Returns a ``PointCloud`` in frame ``lidar`` with x y z as points [m] and the other fields
    (``intensity``, ``ring`` ...) under their PCD names. Non-finite points are kept here;
    ``perception.io.load_cloud`` drops and counts them.

    Raises:
        BadInput: not a PCD file, an unsupported header, or data shorter than the header says.

    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise BadInput(path, f"cannot read: {e.strerror}") from e
    head, pos = _header(raw, path)
    dt = _dtype(head, path)
    for axis in "xyz":
        if axis not in dt.names:
            raise BadInput(path, f"PCD has no field {axis!r}; fields: {list(dt.names)}")
    try:
        n = int(head["POINTS"][0])
    except ValueError as e:
        raise BadInput(path, f"PCD POINTS is not an integer: {head['POINTS']}") from e
    mode = head["DATA"][0].lower() if head["DATA"] else ""
    body = raw[pos:]
    if mode == "ascii":
        text = body.decode("ascii", errors="replace").split()
        ncol = sum(int(np.prod(dt[f].shape)) or 1 for f in dt.names)
        if len(text) < n * ncol:
            raise BadInput(path, f"truncated: ascii data holds {len(text) // max(ncol, 1)} of "
                                 f"{n} points")
        try:
            vals = np.array(text[:n * ncol], dtype=np.float64).reshape(n, ncol)
        except ValueError as e:
            raise BadInput(path, f"ascii data is not numeric: {e}") from e
        arr = np.zeros(n, dt)
        col = 0
        for f in dt.names:
            w = int(np.prod(dt[f].shape)) or 1
            arr[f] = vals[:, col] if w == 1 else vals[:, col:col + w]
            col += w
    elif mode == "binary":
        if len(body) < n * dt.itemsize:
            raise BadInput(path, f"truncated: binary data has {len(body)} bytes, expected "
                                 f"{n * dt.itemsize} for {n} points")
        arr = np.frombuffer(body, dt, count=n)
    elif mode == "binary_compressed":
        if len(body) < 8:
            raise BadInput(path, "truncated: binary_compressed data has no size header")
        csize, usize = struct.unpack("<II", body[:8])
        if usize != n * dt.itemsize or len(body) < 8 + csize:
            raise BadInput(path, f"truncated or corrupt binary_compressed data: {len(body) - 8} of "
                                 f"{csize} compressed bytes, {usize} of {n * dt.itemsize} expected "
                                 f"uncompressed")
        try:
            flat = lzf_decompress(body[8:8 + csize], usize)
        except ValueError as e:
            raise BadInput(path, f"corrupt LZF data: {e}") from e
        arr = np.zeros(n, dt)  # the compressed layout stores each field contiguously
        off = 0
        for f in dt.names:
            sub = dt[f]
            arr[f] = np.frombuffer(flat, sub, count=n, offset=off)
            off += n * sub.itemsize
    else:
        raise BadInput(path, f"PCD DATA {mode!r} unknown; expected ascii, binary or binary_compressed")
    points = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float64)
    fields = {f: np.array(arr[f]) for f in dt.names if f not in "xyz" and not f.startswith("_pad")}
    return PointCloud(points, fields)


def encode_pcd(cloud: PointCloud) -> bytes:
    """The cloud as PCD v0.7 ``DATA binary`` bytes: x y z float32, then each field as stored."""
    names = ["x", "y", "z"]
    cols: list[np.ndarray] = [cloud.points[:, i].astype("<f4") for i in range(3)]
    for k, v in cloud.fields.items():
        if v.ndim != 1:
            continue
        v = v.astype("<f4") if v.dtype.kind == "f" else v.astype(v.dtype.newbyteorder("<"))
        names.append(k)
        cols.append(v)
    dt = np.dtype([(n, c.dtype) for n, c in zip(names, cols, strict=True)])
    arr = np.empty(len(cloud), dt)
    for n, c in zip(names, cols, strict=True):
        arr[n] = c
    types = {"f": "F", "u": "U", "i": "I", "b": "U"}
    head = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(names)}\n"
        f"SIZE {' '.join(str(c.dtype.itemsize) for c in cols)}\n"
        f"TYPE {' '.join(types[c.dtype.kind] for c in cols)}\n"
        f"COUNT {' '.join('1' for _ in cols)}\n"
        f"WIDTH {len(cloud)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(cloud)}\nDATA binary\n"
    )
    return head.encode("ascii") + arr.tobytes()
