"""Line refinement of detected arches: HSV, vertical-edge kernels, LSD, merge, NMS (seed 000, III.B.2)."""

from perception.lines.edges import KERNEL_FALLING, KERNEL_RISING, edge_image, to_hsv
from perception.lines.refine import ArchEdges, LineConfig, TileDebug, box_edges, refine_box
from perception.lines.segments import Line, detect_segments, merge_lines, nms_lines, to_lines

__all__ = ["KERNEL_FALLING", "KERNEL_RISING", "ArchEdges", "Line", "LineConfig", "TileDebug", "box_edges",
           "detect_segments", "edge_image", "merge_lines", "nms_lines", "refine_box", "to_hsv", "to_lines"]
