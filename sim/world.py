"""A scene ready to render: tunnel mesh, ray caster, the rig's boom and its two sensors."""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput, Unreachable
from sim.raycast import Raycaster
from sim.sensors.camera import CameraImage, CameraModel
from sim.sensors.lidar import LidarModel, LidarScan
from sim.sensors.poses import T_world_base, default_scan_joints
from sim.tunnel import Tunnel, build_tunnel

__all__ = ["SimWorld"]


class SimWorld:
    """Everything needed to take captures of a ``Scene``; build once, render many times.

    Args:
        scene: the validated scene.
        tunnel: the mesh to render (default ``build_tunnel(scene)``; pass
            ``world.tunnel.sprayed(t)`` for an after-spraying scan).
        robot: the boom (default ``kinematics.load_robot()``).

    Poses are 4x4 ``T_world_frame`` [m]; joint vectors ``q`` have 5 values.

    """

    def __init__(self, scene, tunnel: Tunnel | None = None, robot=None) -> None:
        from kinematics.robot import load_robot

        self.scene = scene
        self.tunnel = tunnel if tunnel is not None else build_tunnel(scene)
        self.robot = robot if robot is not None else load_robot()
        self.T_world_base = T_world_base(scene.rig.base_pose)
        self.raycaster = Raycaster(self.tunnel)
        self.lidar = LidarModel(scene.sensors.lidar)
        self.camera = CameraModel(scene.sensors.camera)
        self._scan_joints: list[np.ndarray] | None = None

    def with_tunnel(self, tunnel: Tunnel) -> SimWorld:
        """The same scene, robot and sensors around another mesh (e.g. the sprayed one)."""
        w = SimWorld(self.scene, tunnel, self.robot)
        w.camera = self.camera  # keeps the cached pixel rays
        w._scan_joints = self._scan_joints
        return w

    def scan_joints(self) -> list[np.ndarray]:
        """The capture poses: ``rig.scan_joints``, else the default sweep (sim.sensors.poses)."""
        if self._scan_joints is None:
            given = self.scene.rig.scan_joints
            if given:
                self._scan_joints = [self.check_joints(q, f"rig.scan_joints[{i}]")
                                     for i, q in enumerate(given)]
            else:
                try:
                    self._scan_joints = default_scan_joints(self.scene, self.robot)
                except Unreachable as e:
                    raise BadInput(self.scene.source, f"no default scan pose reaches the arches from "
                                   f"rig.base_pose {list(self.scene.rig.base_pose)} (the boom sprays "
                                   "9-16 m ahead of base_link); move the rig or give rig.scan_joints"
                                   ) from e
        return self._scan_joints

    def random_joints(self, n: int, seed: int = 0, spread: float = 1.0) -> np.ndarray:
        """``n`` boom poses (n, 5) scattered around the scan poses, within the joint limits.

        Each is a scan pose plus uniform offsets of up to ``spread`` times (0.08 rad slew,
        0.06 rad lift, 0.6 m telescope, pi wrist roll, 0.25 rad tilt): varied views of the
        arches for detector training (images via ``image``), seeded by the scene seed and
        ``seed``.
        """
        rng = self.rng(seed, 5)
        base = np.array(self.scan_joints())
        amp = spread * np.array([0.08, 0.06, 0.6, np.pi, 0.25])
        q = base[rng.integers(0, len(base), n)] + rng.uniform(-1, 1, (n, 5)) * amp
        return np.clip(q, self.robot.limits.lower, self.robot.limits.upper)

    def check_joints(self, q, key: str = "q") -> np.ndarray:
        """``q`` as (5,) floats; ``BadInput(scene file, ...)`` naming ``key`` if it is out of limits."""
        q = self.robot.check_q(q, key)
        lim = self.robot.limits
        bad = np.flatnonzero((q < lim.lower - 1e-9) | (q > lim.upper + 1e-9))
        if len(bad):
            i = int(bad[0])
            raise BadInput(self.scene.source, f"{key}: {self.robot.joint_names[i]} = {q[i]:g} is "
                           f"outside its limits [{lim.lower[i]:g}, {lim.upper[i]:g}]")
        return q

    def T_world(self, q: np.ndarray, frame: str) -> np.ndarray:
        """4x4 pose of a robot frame in ``world`` at joints ``q``."""
        return self.T_world_base @ self.robot.T_base_frame(q, frame)

    def rng(self, *stream: int) -> np.random.Generator:
        """A generator fixed by the scene's seed and ``stream`` (e.g. capture id, sensor)."""
        return np.random.default_rng(np.random.SeedSequence([int(self.scene.seed), *stream]))

    def scan(self, q: np.ndarray, capture: int = 0, boards=()) -> LidarScan:
        """The LiDAR frame at boom pose ``q`` (noise seeded by scene seed and ``capture``)."""
        return self.scan_at(self.T_world(q, "lidar"), capture, boards)

    def scan_at(self, T_world_lidar: np.ndarray, capture: int = 0, boards=()) -> LidarScan:
        """The LiDAR frame from any sensor pose."""
        return self.lidar.scan(self.raycaster, T_world_lidar, self.rng(capture, 1), boards)

    def image(self, q: np.ndarray, capture: int = 0, boards=()) -> CameraImage:
        """The camera image at boom pose ``q``, with material mask and arch boxes."""
        return self.image_at(self.T_world(q, "camera_optical"), capture, boards)

    def image_at(self, T_world_camera: np.ndarray, capture: int = 0, boards=()) -> CameraImage:
        """The camera image from any camera pose (e.g. random poses for detector training)."""
        return self.camera.render(self.raycaster, T_world_camera, self.rng(capture, 2),
                                  self.scene.sensors.dust, boards, texture_seed=int(self.scene.seed))
