"""A chain of filters built from config, reporting what each step removed."""

from __future__ import annotations

import logging
from dataclasses import dataclass

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.angle_crop import AngleCrop
from perception.filters.base import Filter, FilterResult
from perception.filters.passthrough import PassThrough
from perception.filters.radius import RadiusOutlier
from perception.filters.range_crop import RangeCrop
from perception.filters.statistical import StatisticalOutlier
from perception.filters.voxel import VoxelDownsample

__all__ = ["FILTERS", "FilterChain"]

log = logging.getLogger(__name__)
FILTERS: dict[str, type[Filter]] = {c.name: c for c in (
    AngleCrop, PassThrough, RadiusOutlier, RangeCrop, StatisticalOutlier, VoxelDownsample)}


@dataclass(frozen=True)
class FilterChain:
    """Filters applied in order.

    Config (YAML or JSON): a list of mappings, each with ``type`` (one of ``FILTERS``) and
    that filter's parameters, e.g.::

        - {type: range, min_range: 0.8, max_range: 60}
        - {type: voxel, size: 0.05}
        - {type: radius, radius: 0.25, k: 3}
        - {type: statistical, n: 20, alpha: 2.0}

    """

    filters: tuple[Filter, ...]

    def validate(self) -> None:
        """Every member is a Filter."""
        for f in self.filters:
            if not isinstance(f, Filter):
                raise BadInput("filters", f"expected Filter instances, got {type(f).__name__}")

    def __post_init__(self) -> None:
        object.__setattr__(self, "filters", tuple(self.filters))
        self.validate()

    @classmethod
    def from_config(cls, cfg: list[dict], source: str = "filters") -> FilterChain:
        """Build from a list of ``{type: ..., params...}``; unknown types or keys are rejected."""
        if not isinstance(cfg, list):
            raise BadInput(source, f"expected a list of filters, got {type(cfg).__name__}")
        out = []
        for i, item in enumerate(cfg):
            if not isinstance(item, dict) or "type" not in item:
                raise BadInput(f"{source}[{i}]", "expected a mapping with a 'type' key")
            params = dict(item)
            kind = params.pop("type")
            if kind not in FILTERS:
                raise BadInput(f"{source}[{i}]", f"unknown filter type {kind!r}; known: {sorted(FILTERS)}")
            out.append(FILTERS[kind].from_config(params))
        return cls(tuple(out))

    def apply(self, cloud: PointCloud) -> tuple[PointCloud, list[FilterResult]]:
        """Run every filter; returns the final cloud and one result per step (``removed`` counts)."""
        results = []
        for f in self.filters:
            r = f.apply(cloud)
            log.info("filter %s removed %d of %d points", r.name, r.removed, len(cloud))
            results.append(r)
            cloud = r.cloud
        return cloud, results
