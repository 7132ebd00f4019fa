"""KD-tree query settings shared by the filters and the registration."""

from __future__ import annotations

__all__ = ["workers_for"]


def workers_for(n: int, k: int = 1) -> int:
    """Query threads for n points with k neighbours each.

    One for small jobs (n * k < 20 000), where starting threads costs more than it saves,
    else all cores.
    """
    return 1 if n * k < 20000 else -1
