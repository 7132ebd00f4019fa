"""Sprayed thickness between a before and an after scan, per point and per bay."""

from perception.thickness.colour import thickness_colours
from perception.thickness.measure import ThicknessConfig, ThicknessResult, measure_thickness
from perception.thickness.stats import bay_ranges, thickness_stats, thickness_summary

__all__ = ["ThicknessConfig", "ThicknessResult", "bay_ranges", "measure_thickness", "thickness_colours",
           "thickness_stats", "thickness_summary"]
