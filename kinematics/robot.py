"""A robot model loaded from URDF through Pinocchio: frames, forward kinematics, Jacobians.

Only kinematics are loaded. Mesh references are resolved (``package://`` from given
package roots, ``file://`` and relative paths); geometry whose mesh does not exist is
dropped with one warning that names every missing mesh, so that real URDFs with
absolute paths of other machines still load.
"""

from __future__ import annotations

import logging
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput, FrameNotFound
from kinematics.limits import JointLimits, load_limits_yaml

__all__ = ["Robot", "default_urdf", "load_robot"]

log = logging.getLogger(__name__)

URDF_DIR = Path(__file__).resolve().parent.parent / "urdf"


def default_urdf() -> Path:
    """The shipped AMV 4200H boom (urdf/amv4200h.urdf)."""
    return URDF_DIR / "amv4200h.urdf"


def _resolve_mesh(filename: str, urdf_path: Path, roots: Mapping[str, Path]) -> Path | None:
    """The local file a URDF mesh reference points at, or None if it is not here."""
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://"):].partition("/")
        candidates = []
        if pkg in roots:
            candidates.append(roots[pkg] / rest)
        # Common layout: <package>/urdf/robot.urdf, so the package root is two levels up.
        candidates.append(urdf_path.parent.parent / rest)
    elif filename.startswith("file://"):
        candidates = [Path(filename[len("file://"):])]
    else:
        p = Path(filename)
        candidates = [p if p.is_absolute() else urdf_path.parent / p]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    return None


def _prepare_xml(
    urdf_path: Path, package_roots: Mapping[str, str | Path] | Sequence[str | Path] | None
) -> tuple[str, list[str]]:
    """The URDF text with meshes resolved to absolute paths, and the missing meshes."""
    if not urdf_path.is_file():
        raise BadInput(urdf_path, "no such URDF file")
    try:
        tree = ET.parse(urdf_path)
    except ET.ParseError as e:
        raise BadInput(urdf_path, f"malformed XML: {e}") from e
    root = tree.getroot()
    if root.tag != "robot":
        raise BadInput(urdf_path, f"expected a <robot> root element, got <{root.tag}>")
    roots: dict[str, Path] = {}
    if isinstance(package_roots, Mapping):
        roots = {k: Path(v) for k, v in package_roots.items()}
    elif package_roots is not None:
        for d in map(Path, package_roots):
            roots[d.name] = d
            if d.is_dir():
                for sub in d.iterdir():
                    roots.setdefault(sub.name, sub)
    missing: list[str] = []
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for elem in list(link.findall(tag)):
                mesh = elem.find("geometry/mesh")
                if mesh is None:
                    continue
                filename = mesh.get("filename", "")
                found = _resolve_mesh(filename, urdf_path, roots)
                if found is None:
                    missing.append(filename)
                    link.remove(elem)
                else:
                    mesh.set("filename", str(found))
    return ET.tostring(root, encoding="unicode"), missing


class Robot:
    """Kinematic model of a serial robot from URDF.

    Joint vectors ``q`` list the robot's 1-DOF joints (revolute, prismatic) in model order;
    ``joint_names`` gives that order. Frames are URDF links (and joints); ``base`` is the
    URDF's root link and every transform returned is ``T_base_frame``.
    """

    def __init__(self, urdf_path: Path, xml: str, tool: str | None,
                 limits_path: Path | None) -> None:
        import pinocchio as pin

        self._pin = pin
        self.urdf_path = urdf_path
        self.xml = xml
        try:
            self.model = pin.buildModelFromXML(xml)
        except Exception as e:  # pinocchio raises ValueError/RuntimeError on bad URDFs
            raise BadInput(urdf_path, f"Pinocchio cannot build a model: {e}") from e
        # A 1-DOF joint whose range is a single value (RoBétArmé's scraper joint) cannot
        # move: lock it, so that q lists only joints that can be commanded.
        m = self.model
        locked = [jid for jid in range(1, m.njoints) if m.joints[jid].nq == 1
                  and m.upperPositionLimit[m.joints[jid].idx_q]
                  - m.lowerPositionLimit[m.joints[jid].idx_q] <= 1e-12]
        self.locked_joints = tuple(m.names[j] for j in locked)
        if locked:
            q_ref = np.array(m.lowerPositionLimit, float)
            q_ref[~np.isfinite(q_ref)] = 0.0
            self.model = pin.buildReducedModel(m, locked, q_ref)
        self.data = self.model.createData()
        m = self.model
        names = []
        for jid in range(1, m.njoints):
            j = m.joints[jid]
            if j.nq != 1 or j.nv != 1:
                raise BadInput(urdf_path, f"joint {m.names[jid]!r} has {j.nq} position "
                               "coordinates; only revolute and prismatic joints are supported")
            names.append(m.names[jid])
        if not names:
            raise BadInput(urdf_path, "the URDF has no movable joint")
        self.joint_names: tuple[str, ...] = tuple(names)
        self.nq = len(names)
        ET_root = ET.fromstring(xml)
        self.name = ET_root.get("name", urdf_path.stem)
        self.prismatic = tuple(
            next(e.get("type") == "prismatic" for e in ET_root.findall("joint") if e.get("name") == n)
            for n in names
        )
        self.frames: tuple[str, ...] = tuple(
            f.name for f in m.frames if f.type == pin.FrameType.BODY
        )
        self._frame_ids = {f.name: i for i, f in reversed(list(enumerate(m.frames)))}
        self.base = self.frames[0] if self.frames else "universe"
        if tool is None:
            tool = self.frames[-1]
        self.frame_id(tool)
        self.tool = tool
        self.limits = self._limits(limits_path)

    def _limits(self, limits_path: Path | None) -> JointLimits:
        m = self.model
        lower = np.array(m.lowerPositionLimit, float)
        upper = np.array(m.upperPositionLimit, float)
        vel = np.array(m.velocityLimit, float)
        if np.any(~np.isfinite(lower)) or np.any(~np.isfinite(upper)):
            raise BadInput(self.urdf_path, "every joint needs finite <limit lower upper>")
        if np.any(vel <= 0) or np.any(~np.isfinite(vel)):
            raise BadInput(self.urdf_path, "every joint needs <limit velocity> > 0")
        if limits_path is not None:
            acc, jerk = load_limits_yaml(limits_path, self.joint_names)
            source = (limits_path.name + " beside the URDF"
                      if limits_path.parent.resolve() == self.urdf_path.parent.resolve()
                      else str(limits_path))
        else:
            # No published acceleration and jerk: reach full speed in 0.5 s, full
            # acceleration in 0.25 s. Stated in `source` so that a report can say so.
            acc, jerk = vel / 0.5, vel / 0.5 / 0.25
            source = "derived: acceleration = velocity / 0.5 s, jerk = acceleration / 0.25 s"
        return JointLimits(self.joint_names, lower, upper, vel, acc, jerk, source)

    # -- inputs ---------------------------------------------------------------------
    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """``q`` as a float array of shape (nq,); ``BadInput`` on a wrong length or NaN."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            raise BadInput(name, f"expected {self.nq} joint values {list(self.joint_names)}, "
                           f"got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise BadInput(name, f"joint values must be finite, got {arr.tolist()}")
        return arr

    def frame_id(self, frame: str) -> int:
        """Pinocchio frame index of ``frame``; ``FrameNotFound`` lists the frames there are."""
        try:
            return self._frame_ids[frame]
        except KeyError:
            raise FrameNotFound(frame, self.frames) from None

    def clamp(self, q: np.ndarray) -> np.ndarray:
        """``q`` clipped into the position limits."""
        return self.limits.clamp(self.check_q(q))

    def neutral(self) -> np.ndarray:
        """The middle of every joint's range."""
        return 0.5 * (self.limits.lower + self.limits.upper)

    # -- kinematics -----------------------------------------------------------------
    def T_base_frame(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """4x4 pose of ``frame`` (default: the tool) in the base frame at joints ``q``."""
        fid = self.frame_id(frame or self.tool)
        q = self.check_q(q)
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[fid].homogeneous)

    def T_base_frames(self, q: np.ndarray, frames: list[str]) -> np.ndarray:
        """Poses of several frames at joints ``q`` from one FK pass, shape (len(frames), 4, 4)."""
        fids = [self.frame_id(f) for f in frames]
        q = self.check_q(q)
        self._pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[f].homogeneous for f in fids])

    def collision_shapes(self) -> list[tuple[str, np.ndarray, str, np.ndarray]]:
        """Box and cylinder collision elements: (link, T_link_shape, kind, size).

        ``size`` is (x, y, z) [m] for a box and (radius, length) [m] for a cylinder (along
        the shape's z). Mesh collisions are not listed.
        """
        from scipy.spatial.transform import Rotation

        out = []
        for link in ET.fromstring(self.xml).iter("link"):
            for col in link.findall("collision"):
                geom = col.find("geometry")
                if geom is None or not len(geom):
                    continue
                shape = geom[0]
                org = col.find("origin")
                T = np.eye(4)
                if org is not None:
                    T[:3, 3] = [float(v) for v in org.get("xyz", "0 0 0").split()]
                    rpy = [float(v) for v in org.get("rpy", "0 0 0").split()]
                    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
                if shape.tag == "box":
                    out.append((link.get("name"), T, "box",
                                np.array([float(v) for v in shape.get("size").split()])))
                elif shape.tag == "cylinder":
                    out.append((link.get("name"), T, "cylinder",
                                np.array([float(shape.get("radius")), float(shape.get("length"))])))
        return out

    def T_a_b(self, q: np.ndarray, a: str, b: str) -> np.ndarray:
        """4x4 transform mapping frame ``b`` coordinates to frame ``a`` at joints ``q``."""
        T_base_a = self.T_base_frame(q, a)
        T_base_b = self.T_base_frame(q, b)
        return np.linalg.solve(T_base_a, T_base_b)

    def jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """6 x nq Jacobian of ``frame`` in base axes.

        Rows 0-2: linear velocity of the frame origin [m/s per joint unit/s]; rows 3-5:
        angular velocity [rad/s per joint unit/s].
        """
        fid = self.frame_id(frame or self.tool)
        q = self.check_q(q)
        pin = self._pin
        return np.array(pin.computeFrameJacobian(self.model, self.data, q, fid,
                                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))

    def summary(self) -> str:
        """Human-readable joints, limits and frames."""
        lim = self.limits
        lines = [f"robot {self.name} ({self.urdf_path.name}): {self.nq} joints, base "
                 f"{self.base!r}, tool {self.tool!r}",
                 f"{'joint':<14}{'type':<11}{'lower':>9}{'upper':>9}{'vel':>8}{'acc':>8}{'jerk':>8}"]
        for i, n in enumerate(self.joint_names):
            unit = "m" if self.prismatic[i] else "rad"
            lines.append(f"{n:<14}{('prismatic' if self.prismatic[i] else 'revolute'):<11}"
                         f"{lim.lower[i]:>9.3f}{lim.upper[i]:>9.3f}{lim.velocity[i]:>8.2f}"
                         f"{lim.acceleration[i]:>8.2f}{lim.jerk[i]:>8.2f}  [{unit}, /s, /s^2, /s^3]")
        if self.locked_joints:
            lines.append("locked (zero range): " + ", ".join(self.locked_joints))
        lines.append(f"acceleration/jerk limits: {lim.source}")
        lines.append("frames: " + ", ".join(self.frames))
        return "\n".join(lines)


def load_robot(
    urdf: str | Path | None = None,
    tool: str | None = None,
    package_roots: Mapping[str, str | Path] | Sequence[str | Path] | None = None,
    limits: str | Path | None = None,
) -> Robot:
    """Load a robot from URDF.

    Args:
        urdf: the URDF file; default the shipped AMV 4200H boom.
        tool: the tool frame (default ``nozzle`` for the boom, else the last link).
        package_roots: where ``package://NAME/...`` lives: a mapping NAME -> folder, or
            folders that are (or contain) package folders.
        limits: acceleration/jerk YAML; default ``limits.yaml`` beside the URDF when its
            ``robot:`` names this robot, else derived from the velocity limits.

    """
    urdf_path = Path(urdf) if urdf is not None else default_urdf()
    xml, missing = _prepare_xml(urdf_path, package_roots)
    missing = list(dict.fromkeys(missing))
    if missing:
        warnings.warn(f"{urdf_path.name}: {len(missing)} mesh file(s) not found, loading "
                      f"kinematics without them: {', '.join(missing)}", stacklevel=2)
    limits_path = Path(limits) if limits is not None else None
    if limits_path is None:
        cand = urdf_path.parent / "limits.yaml"
        if cand.is_file():
            import yaml

            try:
                doc = yaml.safe_load(cand.read_text()) or {}
            except yaml.YAMLError:
                doc = {}
            name = ET.fromstring(xml).get("name")
            if isinstance(doc, dict) and doc.get("robot") == name:
                limits_path = cand
    if tool is None and urdf_path.resolve() == default_urdf().resolve():
        tool = "nozzle"
    return Robot(urdf_path, xml, tool, limits_path)
