"""Spray parameters: the scene's ``spray:`` block and the planner's own settings."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from kinematics.errors import BadInput

__all__ = ["SprayParams"]


@dataclass(frozen=True)
class SprayParams:
    """What to spray and how (defaults: ARCHITECTURE.md and shared/facts/shotcrete_process.md).

    Attributes:
        target_thickness: total lining thickness [m].
        flow_rate_m3_h: pump output [m^3/h].
        rebound: share of material that bounces off (0..1).
        standoff: nozzle-to-surface distance [m].
        sigma_ref: footprint standard deviation at the standoff [m].
        layer_max: thickest layer one pass may build [m].
        max_angle_deg: largest spray angle off the surface normal [deg].
        spacing_factor: line spacing in units of sigma_ref. Parallel Gaussian passes d
            apart ripple by about 2 exp(-2 pi^2 sigma^2 / d^2): 8.5 % for d = 2.5 sigma, and
            layers are offset by half a spacing, which cancels that ripple between layers.
        overrun: how far each line runs past the bay edge, over the arch flange [m].
        foot_overrun_factor: how far the lowest line of each wall aims past the area's foot,
            in units of sigma_ref. A comb of Gaussian lines reaches its full thickness only
            about 1.3 sigma inside its last line: the comb ends this far out so that the foot
            is within 10 % of the target. The foot is where the area's wall meets the floor
            (``fit_surface``); 0.75 (0.11 m) since the fifteenth session, 2/3 before, when a
            strip of floor points had carried the profile on under the floor.
        seam_overlap_factor: how far the lines run past the middle of an arch that ends the
            job, onto the neighbouring lining, in units of sigma_ref (shared arches inside the
            job need none: both bays' lines meet there).
        spray_turnarounds: keep spraying through the turnaround between neighbouring lines
            of a layer (the nozzle turns above the arch); each line is shortened at that end
            by what the turnaround lays, so that the layer stays even.
        embed_arches: first layer starts with passes along each arch edge.
        embed_speed: nozzle speed of those passes [m/s].
        seam_embed_factor: at an arch that ends the job, its embed pass lays this much more
            than the others (it runs at embed_speed / (1 + factor)), and the first layer's
            lines beside it give up 40 % of that extra. A Gaussian comb that ends at the arch
            lays only half the layer there; material along the arch edge fills that seam for
            less than running every line past the arch (docs/planner.md has the figures).
        max_lean_deg: where no pose within max_angle_deg of the normal reaches a line (a wall's
            foot beside the floor, seen from a rig that stands close), the line may lean up the
            wall (toward +z of the base frame) up to this far, the smallest of 15, 25, 35, ...
            deg that reaches (where those leave most of the line unreached, down the wall:
            rock behind an obstacle on the crown's side); the bay report lists those parts
            (``leaned``) and the trajectory their time intervals, which the verifier judges
            against their planned lean. At or
            below max_angle_deg: such parts are left unsprayed and reported unreachable.
        skip_out_of_tolerance: turn the spray off on every sample where the jet would leave
            the verifier's tolerances (standoff band, angle, planned lean) on the areas' own
            surface: rough rock whose footprints the smoothed path cannot follow (rubble at a
            wall's foot). The bay report lists those parts (``out_of_tolerance``) and counts
            them unsprayed; the trajectory then verifies on that surface. Off (the default):
            they are sprayed with the nozzle on the smoothed surface, as on rough rock in
            practice, and the verifier counts them.
        sample_step: nozzle path spacing for IK [m].
        smoothing: Gaussian smoothing length of pass paths [m] (normals: twice that).
        dt: trajectory sample period [s], at most 0.02.
        keep_off: least distance of nozzle and boom from the surface [m].
        min_speed, max_speed: allowed nozzle speeds [m/s] (operator range of the AMV 4200H).

    """

    target_thickness: float = 0.10
    flow_rate_m3_h: float = 10.0
    rebound: float = 0.10
    standoff: float = 1.5
    sigma_ref: float = 0.15
    layer_max: float = 0.07
    max_angle_deg: float = 10.0
    spacing_factor: float = 2.5
    overrun: float = 0.075
    foot_overrun_factor: float = 0.75
    seam_overlap_factor: float = 0.0
    spray_turnarounds: bool = True
    embed_arches: bool = True
    embed_speed: float = 0.3
    seam_embed_factor: float = 1.15
    max_lean_deg: float = 45.0
    skip_out_of_tolerance: bool = False
    sample_step: float = 0.02
    smoothing: float = 0.1
    dt: float = 0.02
    keep_off: float = 0.3
    min_speed: float = 0.05
    max_speed: float = 0.7

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``BadInput`` naming the key whose value is out of range."""
        positive = ("target_thickness", "flow_rate_m3_h", "standoff", "sigma_ref", "layer_max",
                    "spacing_factor", "embed_speed", "sample_step", "smoothing", "dt", "min_speed", "max_speed")
        for k in positive:
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise BadInput(f"spray.{k}", f"must be a number > 0, got {v!r}")
        if not 0 <= self.rebound < 1:
            raise BadInput("spray.rebound", f"must be in [0, 1), got {self.rebound}")
        if not 0 <= self.max_angle_deg < 60:
            raise BadInput("spray.max_angle_deg", f"must be in [0, 60), got {self.max_angle_deg}")
        if self.dt > 0.02:
            raise BadInput("spray.dt", f"must be at most 0.02 s, got {self.dt}")
        for k in ("overrun", "foot_overrun_factor", "seam_overlap_factor", "seam_embed_factor", "keep_off"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise BadInput(f"spray.{k}", f"must be a number >= 0, got {v!r}")
        if not (isinstance(self.max_lean_deg, (int, float)) and 0 <= self.max_lean_deg < 80):
            raise BadInput("spray.max_lean_deg", f"must be in [0, 80), got {self.max_lean_deg!r}")
        for k in ("spray_turnarounds", "embed_arches", "skip_out_of_tolerance"):
            v = getattr(self, k)
            if not isinstance(v, bool):
                raise BadInput(f"spray.{k}", f"must be true or false, got {v!r}")
        if self.min_speed > self.max_speed:
            raise BadInput("spray.min_speed", "must be <= max_speed")

    @property
    def flow_rate_m3_s(self) -> float:
        """Pump output [m^3/s]."""
        return self.flow_rate_m3_h / 3600.0

    @property
    def spacing(self) -> float:
        """Distance between neighbouring lines of one layer [m]."""
        return self.spacing_factor * self.sigma_ref

    @property
    def foot_overrun(self) -> float:
        """How far the lowest line of each wall aims past the area's foot [m]."""
        return self.foot_overrun_factor * self.sigma_ref

    @property
    def seam_overlap(self) -> float:
        """How far lines run past the middle of an arch that ends the job [m]."""
        return self.seam_overlap_factor * self.sigma_ref

    @property
    def layers(self) -> int:
        """Number of layers: the target in layers of at most ``layer_max``."""
        return max(1, math.ceil(self.target_thickness / self.layer_max - 1e-9))

    @property
    def layer_thickness(self) -> float:
        """Thickness each layer builds [m]."""
        return self.target_thickness / self.layers

    @property
    def pass_speed(self) -> float:
        """Nozzle speed along a spray line [m/s]: v = (1 - rebound) Q / (layer * spacing)."""
        return (1 - self.rebound) * self.flow_rate_m3_s / (self.layer_thickness * self.spacing)

    def lower_bound_s(self, area_m2: float) -> float:
        """Physical least spray time of an area [s] (ARCHITECTURE.md)."""
        return area_m2 * self.target_thickness / ((1 - self.rebound) * self.flow_rate_m3_s)

    @classmethod
    def from_dict(cls, d: dict | None, source: str = "spray") -> SprayParams:
        """Build from a mapping; unknown keys are rejected with the list of known ones."""
        d = dict(d or {})
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise BadInput(source, f"unknown keys {unknown}; known keys: {known}")
        try:
            return cls(**d)
        except TypeError as e:
            raise BadInput(source, str(e)) from e

    def replace(self, **changes: object) -> SprayParams:
        """A copy with some values changed (validated)."""
        return SprayParams.from_dict({**asdict(self), **changes})

    def as_dict(self) -> dict:
        """All values, by name."""
        return asdict(self)
