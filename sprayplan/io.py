"""Output files: written atomically (temp file in the same folder, then rename)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

__all__ = ["read_json", "write_bytes_atomic", "write_json_atomic", "write_text_atomic"]


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """UTF-8 text, atomically."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | Path, obj: object, compact: bool = False) -> Path:
    """JSON (UTF-8), atomically; NaN is refused rather than written as invalid JSON.

    ``compact`` drops indentation and spaces (for large sample arrays).
    """
    text = (json.dumps(obj, separators=(",", ":"), allow_nan=False) if compact
            else json.dumps(obj, indent=1, allow_nan=False))
    return write_text_atomic(path, text + "\n")


def read_json(path: str | Path) -> object:
    """A JSON input file; ``BadInput`` naming it when missing or not JSON."""
    from kinematics.errors import BadInput

    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BadInput(path, "no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise BadInput(path, f"not JSON: {e}") from e
