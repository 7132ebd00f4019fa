"""The one exception root of sprayplan and its subclasses.

It lives in ``kinematics`` because that is the one package every other package may
import (ARCHITECTURE.md: kinematics imports nothing of ours). ``sprayplan.errors``
re-exports the same classes.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

__all__ = ["BadInput", "FrameNotFound", "SprayplanError", "Unreachable"]


class SprayplanError(Exception):
    """Root of every error sprayplan raises on purpose."""


class BadInput(SprayplanError):
    """Input that cannot be used: a file, a value or an argument.

    Attributes:
        path: the file or argument name that is wrong.
        reason: what is wrong and what would have been valid.

    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class FrameNotFound(SprayplanError):
    """A frame name that the robot model does not have.

    Attributes:
        name: the frame asked for.
        available: the frames there are.

    """

    def __init__(self, name: str, available: Iterable[str]) -> None:
        self.name = name
        self.available = tuple(available)
        super().__init__(
            f"frame {name!r} not found; available frames: {', '.join(self.available)}"
        )


class Unreachable(SprayplanError):
    """No joint vector places the tool at the target within tolerance.

    Attributes:
        target: description of the target (position [m] and axis, or an index).
        best_error: the best residual found, ``(position [m], axis angle [rad])``.
        reason: why, in words.

    """

    def __init__(self, target: object, best_error: tuple[float, float], reason: str = "") -> None:
        self.target = target
        self.best_error = (float(best_error[0]), float(best_error[1]))
        self.reason = reason
        msg = (
            f"target {target} unreachable: best residual {self.best_error[0]:.4g} m, "
            f"{self.best_error[1]:.4g} rad"
        )
        if reason:
            msg += f" ({reason})"
        super().__init__(msg)
