"""The scene file: one YAML, every key optional, defaults and allowed values in one place.

The keys and defaults are those of ARCHITECTURE.md ("Scene file"), plus a few the simulator
adds (marked *sim* below, all documented in docs/sim.md). ``load_scene`` rejects unknown keys
(listing the known ones) and out-of-range values (naming the key, the value and what is
allowed) with ``BadInput(path, reason)``.

Units: SI; angles in rad except keys ending in ``_deg``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from kinematics.errors import BadInput

__all__ = [
    "ArchesConfig",
    "CalibrationConfig",
    "CameraConfig",
    "ClutterConfig",
    "LidarConfig",
    "LIDAR_PRESETS",
    "RigConfig",
    "Scene",
    "SensorsConfig",
    "SprayConfig",
    "TunnelConfig",
    "load_scene",
]


def _rng(lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> dict:
    return {"range": (lo, hi, lo_open, hi_open)}


def _f(default: Any, **meta: Any) -> Any:
    if isinstance(default, list | tuple):
        return field(default=tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class TunnelConfig:
    """``tunnel:`` the excavated section.

    profile: ``arch`` | ``circle`` | ``horseshoe`` (docs/sim.md draws each).
    width: span at the springline [m]; wall_height: springline height above the floor [m]
    (for ``circle`` the centre height, below width/2).
    length: along x from the scene's start to the face [m].
    overbreak: largest rock offset outside the design line [m]; roughness: std of the
    per-vertex rock noise [m] (the total offset is clipped to [0, overbreak]).
    face: *sim* close the heading with a rock face at x = length.
    grid: *sim* rock mesh spacing [m].
    """

    profile: str = _f("arch", choices=("arch", "circle", "horseshoe"))
    width: float = _f(9.0, **_rng(1.0, 30.0))
    wall_height: float = _f(3.5, **_rng(0.0, 20.0))
    length: float = _f(16.0, **_rng(1.0, 200.0))
    overbreak: float = _f(0.10, **_rng(0.0, 1.0))
    roughness: float = _f(0.02, **_rng(0.0, 0.2))
    face: bool = _f(True)
    grid: float = _f(0.1, **_rng(0.02, 0.5))


@dataclass(frozen=True)
class ArchesConfig:
    """``arches:`` steel I-section arches at x = first_x + k * spacing, k = 0..count-1.

    flange_width: along x [m]; depth: inward from the design line [m]; thickness: *sim*
    plate thickness of flanges and web [m].
    """

    first_x: float = _f(9.0, **_rng(0.0, None))
    spacing: float = _f(1.0, **_rng(0.0, 20.0, lo_open=True))
    count: int = _f(4, **_rng(0, 200))
    flange_width: float = _f(0.15, **_rng(0.02, 0.5))
    depth: float = _f(0.15, **_rng(0.02, 0.5))
    thickness: float = _f(0.012, **_rng(0.002, 0.05))


@dataclass(frozen=True)
class RigConfig:
    """``rig:`` where the carrier stands and where the boom takes its captures.

    base_pose = [x, y, z, yaw] of ``base_link`` in ``world`` [m, m, m, rad]; scan_joints:
    boom poses of the captures (lists of 5 joint values), empty for the default sweep
    (sim.sensors.poses.default_scan_joints).
    """

    base_pose: tuple = _f((0.0, 0.0, 0.0, 0.0), length=4)
    scan_joints: tuple = _f(())


LIDAR_PRESETS: dict[str, dict[str, Any]] = {
    # Velodyne VLP-16: 16 rings over +-15 deg, 0.2 deg at 10 Hz, 100 m, +-3 cm.
    "vlp16": {"rings": 16, "fov_up_deg": 15.0, "fov_down_deg": -15.0, "azimuth_step_deg": 0.2,
              "max_range": 100.0},
    # Ouster OS1-32 / OS1-64 (gen 2), 1024 columns at 10 Hz, 120 m.
    "os1-32": {"rings": 32, "fov_up_deg": 22.5, "fov_down_deg": -22.5,
               "azimuth_step_deg": 360.0 / 1024, "max_range": 120.0},
    "os1-64": {"rings": 64, "fov_up_deg": 22.5, "fov_down_deg": -22.5,
               "azimuth_step_deg": 360.0 / 1024, "max_range": 120.0},
}


@dataclass(frozen=True)
class LidarConfig:
    """``sensors.lidar:`` a spinning multi-ring LiDAR in the ``lidar`` frame (x forward, z up).

    preset: ``vlp16`` | ``os1-32`` | ``os1-64`` sets rings, FOV, azimuth step and range;
    keys given beside it override it. Rings are evenly spaced from fov_down_deg to fov_up_deg
    (ring 0 lowest). range_noise: std along the ray [m], truncated at 3 std; dropout: share of
    returns lost at random; min_range/max_range [m]; intensity_noise: std [0..255 units].
    """

    preset: str = _f("vlp16", choices=tuple(LIDAR_PRESETS))
    rings: int = _f(16, **_rng(1, 256))
    fov_up_deg: float = _f(15.0, **_rng(-89.0, 89.0))
    fov_down_deg: float = _f(-15.0, **_rng(-89.0, 89.0))
    azimuth_step_deg: float = _f(0.2, **_rng(0.01, 10.0))
    max_range: float = _f(100.0, **_rng(0.0, 1000.0, lo_open=True))
    min_range: float = _f(0.3, **_rng(0.0, 10.0))
    range_noise: float = _f(0.03, **_rng(0.0, 1.0))
    dropout: float = _f(0.01, **_rng(0.0, 1.0, hi_open=True))
    intensity_noise: float = _f(2.0, **_rng(0.0, 50.0))


@dataclass(frozen=True)
class CameraConfig:
    """``sensors.camera:`` pinhole camera with OpenCV distortion in ``camera_optical``.

    width/height [px]; hfov_deg: horizontal field of view of the undistorted pinhole, sets
    fx = fy = width / 2 / tan(hfov / 2), principal point at the centre (+ principal_offset
    [px]); dist = [k1, k2, p1, p2, k3]; rgb: 3 channels, else grey; light: headlight power
    (1 gives mid-grey on albedo 0.5 rock at 3 m); light_offset: headlight position in the
    camera frame [m]; noise: shot-noise scale (std at full white, 0..1 of 255); vignetting:
    brightness lost in the corners (0..1).
    """

    width: int = _f(640, **_rng(16, 8192))
    height: int = _f(480, **_rng(16, 8192))
    hfov_deg: float = _f(70.0, **_rng(10.0, 150.0))
    principal_offset: tuple = _f((0.0, 0.0), length=2)
    dist: tuple = _f((-0.12, 0.03, 0.0005, -0.0003, 0.0), length=5)
    rgb: bool = _f(False)
    light: float = _f(1.0, **_rng(0.0, 100.0, lo_open=True))
    light_offset: tuple = _f((0.0, -0.3, 0.0), length=3)
    noise: float = _f(0.02, **_rng(0.0, 0.5))
    vignetting: float = _f(0.3, **_rng(0.0, 1.0))


@dataclass(frozen=True)
class SensorsConfig:
    """``sensors:`` lidar, camera and dust (0 clear .. 1 dense: attenuation and veiling glare)."""

    lidar: LidarConfig = field(default_factory=LidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    dust: float = _f(0.0, **_rng(0.0, 1.0))


@dataclass(frozen=True)
class SprayConfig:
    """``spray:`` process parameters (used by the planner and coverage; validated here).

    target_thickness [m], flow_rate_m3_h [m3/h], rebound (share lost), standoff [m],
    sigma_ref: jet footprint std at the standoff [m], layer_max: thickest layer per pass [m].
    """

    target_thickness: float = _f(0.10, **_rng(0.0, 1.0, lo_open=True))
    flow_rate_m3_h: float = _f(10.0, **_rng(0.0, 100.0, lo_open=True))
    rebound: float = _f(0.10, **_rng(0.0, 1.0, hi_open=True))
    standoff: float = _f(1.5, **_rng(0.1, 5.0))
    sigma_ref: float = _f(0.15, **_rng(0.0, 2.0, lo_open=True))
    layer_max: float = _f(0.07, **_rng(0.0, 1.0, lo_open=True))


@dataclass(frozen=True)
class ClutterConfig:
    """``clutter:`` *sim* things a real heading has, each off by default.

    A ventilation duct
    under the left crown, a water pipe along the right wall, cables along the left wall, lamps
    on the walls.
    """

    duct: bool = _f(False)
    pipe: bool = _f(False)
    cables: bool = _f(False)
    lamps: bool = _f(False)


@dataclass(frozen=True)
class CalibrationConfig:
    """``calibration:`` *sim* chessboard captures for camera-LiDAR calibration.

    boards: number of captures (0: none); squares: [columns, rows] of squares; square: side
    [m]; distance: [near, far] board distance from the camera [m]; joints: boom poses of the
    board captures, used in turn (empty: the middle pose of the sweep; the default sweep stands 3 m off the
    wall, so boards nearer than that are in free space).
    """

    boards: int = _f(6, **_rng(0, 100))
    squares: tuple = _f((8, 6), length=2)
    square: float = _f(0.10, **_rng(0.02, 0.5))
    distance: tuple = _f((1.5, 2.5), length=2)
    joints: tuple = _f(())


@dataclass(frozen=True)
class Scene:
    """A whole scene: ``load_scene`` builds and validates one; ``to_dict`` gives the YAML back."""

    seed: int = _f(1, **_rng(0, 2**32 - 1))
    tunnel: TunnelConfig = field(default_factory=TunnelConfig)
    arches: ArchesConfig = field(default_factory=ArchesConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    spray: SprayConfig = field(default_factory=SprayConfig)
    clutter: ClutterConfig = field(default_factory=ClutterConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    obstacles: tuple = _f(())  # sim.obstacles.Obstacle records (people, boards, bottles, machines)
    source: str = field(default="<default scene>", compare=False, metadata={"internal": True})

    @property
    def arch_x(self) -> tuple[float, ...]:
        """World x of each arch's centre plane [m]."""
        a = self.arches
        return tuple(a.first_x + k * a.spacing for k in range(a.count))

    def to_dict(self) -> dict:
        """Plain dict of every key (defaults included), loadable by ``load_scene``."""
        return _to_dict(self)

    def to_yaml(self) -> str:
        """The scene as YAML text (every key)."""
        import yaml

        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    def replace(self, **changes: Any) -> Scene:
        """A copy with top-level or dotted keys replaced, validated like a file.

        Example: ``scene.replace(seed=2, **{"tunnel.width": 8.0})``.
        """
        d = self.to_dict()
        for key, value in changes.items():
            node = d
            *head, last = key.replace("__", ".").split(".")
            for k in head:
                node = node.setdefault(k, {})
            node[last] = value
        return _from_dict(d, self.source)

    def validate(self) -> None:
        """Check what single keys cannot: cross-key constraints."""
        _check_cross(self, self.source)


def _to_dict(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_dict(getattr(obj, f.name)) for f in fields(obj)
                if not f.metadata.get("internal")}
    if isinstance(obj, tuple):
        return [_to_dict(v) for v in obj]
    return obj


def _fmt(v: Any) -> str:
    return repr(v) if not isinstance(v, str) else f"'{v}'"


def _check_value(f: dataclasses.Field, value: Any, key: str, path: str) -> Any:
    meta = f.metadata
    default = f.default if f.default is not dataclasses.MISSING else None
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise BadInput(path, f"{key}: {_fmt(value)} is not allowed; expected true or false")
        return value
    if isinstance(default, str):
        choices = meta.get("choices", ())
        if value not in choices:
            raise BadInput(path, f"{key}: {_fmt(value)} is not allowed; expected one of "
                                 f"{', '.join(choices)}")
        return value
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
            raise BadInput(path, f"{key}: {_fmt(value)} is not allowed; expected an integer")
        value = int(value)
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise BadInput(path, f"{key}: {_fmt(value)} is not allowed; expected a number")
        value = float(value)
    elif isinstance(default, tuple):
        return _check_list(f.name, meta, value, key, path)
    if "range" in meta:
        lo, hi, lo_open, hi_open = meta["range"]
        bad = (lo is not None and (value < lo or (lo_open and value == lo))) or \
              (hi is not None and (value > hi or (hi_open and value == hi)))
        if bad:
            left = "(" if lo_open else "["
            right = ")" if hi_open else "]"
            raise BadInput(path, f"{key}: {_fmt(value)} is out of range; allowed "
                                 f"{left}{'-inf' if lo is None else lo}, "
                                 f"{'inf' if hi is None else hi}{right}")
    return value


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _check_list(name: str, meta: dict, value: Any, key: str, path: str) -> tuple:
    if name == "obstacles":
        from sim.obstacles import parse_obstacles

        return parse_obstacles(value, key, path)
    if not isinstance(value, list | tuple):
        raise BadInput(path, f"{key}: {_fmt(value)} is not allowed; expected a list")
    if name == "scan_joints" or name == "joints":
        rows = []
        for i, row in enumerate(value):
            if not isinstance(row, list | tuple) or len(row) != 5 or not all(map(_number, row)):
                raise BadInput(path, f"{key}[{i}]: {_fmt(row)} is not allowed; expected 5 numbers "
                                     "[slew, lift, telescope, wrist_roll, nozzle_tilt]")
            rows.append(tuple(float(v) for v in row))
        return tuple(rows)
    n = meta.get("length")
    if n is not None and len(value) != n:
        raise BadInput(path, f"{key}: {_fmt(list(value))} is not allowed; expected {n} numbers")
    if not all(map(_number, value)):
        raise BadInput(path, f"{key}: {_fmt(list(value))} is not allowed; expected finite numbers")
    if name == "squares":
        if not all(float(v) == int(v) and 2 <= v <= 30 for v in value):
            raise BadInput(path, f"{key}: {_fmt(list(value))} is not allowed; expected 2 integers "
                                 "in [2, 30]")
        return tuple(int(v) for v in value)
    return tuple(float(v) for v in value)


def _section(cls: type, data: Any, prefix: str, path: str) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise BadInput(path, f"{prefix or 'scene'}: expected a mapping of keys, got {_fmt(data)}")
    known = [f.name for f in fields(cls) if not f.metadata.get("internal")]
    for k in data:
        if k not in known:
            where = f"{prefix}.{k}" if prefix else str(k)
            raise BadInput(path, f"unknown key {where!r}; known keys{' of ' + prefix if prefix else ''}: "
                                 f"{', '.join(known)}")
    data = dict(data)
    if cls is LidarConfig:
        preset = data.get("preset", "vlp16")
        if preset in LIDAR_PRESETS:
            data = {**LIDAR_PRESETS[preset], **data}
    kwargs = {}
    for f in fields(cls):
        if f.name not in data:
            continue
        key = f"{prefix}.{f.name}" if prefix else f.name
        sub = {"tunnel": TunnelConfig, "arches": ArchesConfig, "rig": RigConfig,
               "sensors": SensorsConfig, "lidar": LidarConfig, "camera": CameraConfig,
               "spray": SprayConfig, "clutter": ClutterConfig,
               "calibration": CalibrationConfig}.get(f.name)
        if sub is not None and not isinstance(f.default, str | int | float):
            kwargs[f.name] = _section(sub, data[f.name], key, path)
        else:
            kwargs[f.name] = _check_value(f, data[f.name], key, path)
    return cls(**kwargs)


def _check_cross(scene: Scene, path: str) -> None:
    t, a, c = scene.tunnel, scene.arches, scene.sensors.camera
    r = t.width / 2
    if t.profile == "circle" and not t.wall_height < r - 0.5:
        raise BadInput(path, f"tunnel.wall_height: {t.wall_height} is not allowed for profile circle "
                             f"(the centre height); need < width/2 - 0.5 = {r - 0.5:g}")
    if t.profile == "horseshoe" and not t.wall_height <= 2 * r - 0.5:
        raise BadInput(path, f"tunnel.wall_height: {t.wall_height} is not allowed for profile "
                             f"horseshoe; need <= width - 0.5 = {2 * r - 0.5:g}")
    if a.count:
        lo = a.first_x - a.flange_width / 2
        hi = a.first_x + (a.count - 1) * a.spacing + a.flange_width / 2
        if lo < 0 or hi > t.length:
            raise BadInput(path, f"arches: x from {lo:g} to {hi:g} m lies outside the tunnel "
                                 f"(x in [0, {t.length:g}] m, tunnel.length); move first_x, reduce "
                                 "count or spacing, or lengthen the tunnel")
    if a.count > 1 and not a.flange_width < a.spacing:
        raise BadInput(path, f"arches.flange_width: {a.flange_width} must be below arches.spacing "
                             f"{a.spacing} (neighbouring arches would overlap)")
    if not 3 * a.thickness < a.depth:
        raise BadInput(path, f"arches.thickness: {a.thickness} must be below depth/3 = {a.depth / 3:g}")
    if not a.depth < r / 2:
        raise BadInput(path, f"arches.depth: {a.depth} must be below width/4 = {r / 2:g}")
    li = scene.sensors.lidar
    if not li.fov_down_deg <= li.fov_up_deg:
        raise BadInput(path, f"sensors.lidar: fov_down_deg {li.fov_down_deg} must not exceed "
                             f"fov_up_deg {li.fov_up_deg}")
    if li.rings > 1 and li.fov_down_deg == li.fov_up_deg:
        raise BadInput(path, "sensors.lidar: several rings need fov_down_deg < fov_up_deg")
    if not li.min_range < li.max_range:
        raise BadInput(path, f"sensors.lidar: min_range {li.min_range} must be below max_range "
                             f"{li.max_range}")
    if any(abs(v) > 1.0 for v in c.dist):
        raise BadInput(path, f"sensors.camera.dist: {list(c.dist)} is not allowed; each coefficient "
                             "in [-1, 1]")
    near, far = scene.calibration.distance
    if not 0.5 <= near <= far <= 20:
        raise BadInput(path, f"calibration.distance: {[near, far]} is not allowed; need "
                             "0.5 <= near <= far <= 20 m")


def _from_dict(data: Any, path: str) -> Scene:
    scene = _section(Scene, data, "", path)
    scene = dataclasses.replace(scene, source=path)
    scene.validate()
    return scene


def load_scene(path: str | Path | dict | None = None) -> Scene:
    """Load and validate a scene.

    Args:
        path: a YAML file, a dict of the same keys, or None for the default scene
            (every key at its default, ARCHITECTURE.md).

    Returns:
        The validated ``Scene``. Raises ``BadInput(path, reason)`` on an unreadable file,
        an unknown key (listing the known ones) or a value out of range (naming what is allowed).

    """
    if path is None:
        return _from_dict({}, "<default scene>")
    if isinstance(path, dict):
        return _from_dict(path, "<scene dict>")
    import yaml

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise BadInput(p, f"cannot read the scene file: {e.strerror or e}") from e
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise BadInput(p, f"not valid YAML: {str(e).splitlines()[0]}") from e
    return _from_dict(data, str(p))
