"""What every filter is: a frozen config dataclass whose ``apply`` returns what it kept and removed."""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud

__all__ = ["Filter", "FilterResult"]


@dataclass(frozen=True)
class FilterResult:
    """A filter's output.

    Attributes:
        cloud: the points kept.
        removed: how many points the filter removed (for voxels: merged away).
        name: the filter's config name.
        kept_index: for filters that select points, the indices of the kept input points
            (None for filters that make new points, like the voxel grid).

    """

    cloud: PointCloud
    removed: int
    name: str
    kept_index: np.ndarray | None = None


class Filter(abc.ABC):
    """Base of the filters: subclasses are frozen dataclasses with a ``validate()``."""

    name: ClassVar[str] = ""

    def __post_init__(self) -> None:
        self.validate()

    @abc.abstractmethod
    def validate(self) -> None:
        """Raise ``BadInput`` on parameters that make no sense."""

    @abc.abstractmethod
    def keep_mask(self, cloud: PointCloud) -> np.ndarray:
        """Boolean mask of the points to keep (selecting filters)."""

    def apply(self, cloud: PointCloud) -> FilterResult:
        """Filter ``cloud``; the result says how many points went."""
        mask = self.keep_mask(cloud)
        idx = np.flatnonzero(mask)
        return FilterResult(cloud.select(idx), len(cloud) - len(idx), self.name, idx)

    @classmethod
    def from_config(cls, cfg: dict) -> Filter:
        """Build from a config mapping (without ``type``); unknown keys are rejected."""
        known = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(cfg) - set(known))
        if unknown:
            raise BadInput(f"filter {cls.name}", f"unknown keys {unknown}; known: {known}")
        vals = {k: (tuple(v) if isinstance(v, list) else v) for k, v in cfg.items()}
        if "exclude_deg" in vals:
            vals["exclude_deg"] = tuple(tuple(r) for r in vals["exclude_deg"])
        return cls(**vals)
