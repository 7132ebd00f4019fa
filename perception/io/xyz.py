"""Plain-text clouds: XYZ (whitespace) and CSV, with a header row naming extra columns."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud

__all__ = ["read_xyz"]


def read_xyz(path: str | Path) -> PointCloud:
    """Read ``x y z [more ...]`` rows; comma or whitespace separated, ``#`` comments.

    A first row that is not numeric names the columns (``x,y,z,intensity``); without it the
    columns after x y z are named ``f3``, ``f4`` ...

    Raises:
        BadInput: fewer than three columns, ragged rows, or non-numeric values.

    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise BadInput(path, f"cannot read: {e.strerror}") from e
    rows = [ln.replace(",", " ").split() for ln in text.splitlines()
            if ln.strip() and not ln.lstrip().startswith("#")]
    names = None
    if rows:
        try:
            float(rows[0][0])
        except ValueError:
            names = [s.lower() for s in rows[0]]
            rows = rows[1:]
    if not rows:
        raise BadInput(path, "no data rows")
    width = len(rows[0])
    if width < 3:
        raise BadInput(path, f"expected at least 3 columns (x y z), got {width}")
    bad = next((i for i, r in enumerate(rows) if len(r) != width), None)
    if bad is not None:
        raise BadInput(path, f"row {bad + 1} has {len(rows[bad])} columns, expected {width} "
                             f"(truncated or ragged file)")
    try:
        vals = np.array(rows, dtype=np.float64)
    except ValueError as e:
        raise BadInput(path, f"non-numeric value: {e}") from e
    names = names if names and len(names) == width else ["x", "y", "z"] + [f"f{i}" for i in range(3, width)]
    idx = [names.index(a) if a in names else i for i, a in enumerate("xyz")]
    fields = {n: vals[:, i] for i, n in enumerate(names) if i not in idx}
    return PointCloud(vals[:, idx], fields)
