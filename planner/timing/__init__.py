"""Timing: spray passes at constant nozzle speed, Ruckig moves between them."""

from planner.timing.pass_segment import PassSegment, pass_segment
from planner.timing.ruckig_move import RuckigMove, can_stop, ruckig_move
from planner.timing.segment import Segment, sample_segments

__all__ = ["PassSegment", "RuckigMove", "Segment", "can_stop", "pass_segment", "ruckig_move", "sample_segments"]
