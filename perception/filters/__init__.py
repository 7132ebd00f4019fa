"""Point-cloud filters (seed 000 IV.B.1, seed 001 2.2.1), each one concept, chained from config."""

from perception.filters.angle_crop import AngleCrop
from perception.filters.base import Filter, FilterResult
from perception.filters.chain import FILTERS, FilterChain
from perception.filters.passthrough import PassThrough
from perception.filters.radius import RadiusOutlier
from perception.filters.range_crop import RangeCrop
from perception.filters.statistical import StatisticalOutlier
from perception.filters.voxel import VoxelDownsample

__all__ = ["FILTERS", "AngleCrop", "Filter", "FilterChain", "FilterResult", "PassThrough", "RadiusOutlier",
           "RangeCrop", "StatisticalOutlier", "VoxelDownsample"]
