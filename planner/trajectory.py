"""``JointTrajectory``: a sampled joint trajectory, as written to trajectory.json."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import BadInput

__all__ = ["JointTrajectory"]


@dataclass(frozen=True)
class JointTrajectory:
    """Joint trajectory sampled at a fixed period (field names after ROS JointTrajectory).

    Attributes:
        joint_names: joint order of the columns.
        dt: sample period [s], at most 0.02.
        time_from_start: shape (K,) [s], k * dt.
        positions, velocities, accelerations: shape (K, nq), joint units (rad or m).
        spray_on: shape (K,), bool.
        spray: spray parameters it was planned for (flow_rate_m3_s, rebound, sigma_ref, standoff).
        limits: joint name -> {"position": [lo, hi], "velocity", "acceleration", "jerk"}.
        leaned: (start, end, lean_deg) time intervals [s, s, deg] where the planner leans the
            spray axis beyond the allowed angle because nothing closer to the normal reaches
            (planner.params ``max_lean_deg``); the verifier judges them against that lean.

    """

    joint_names: tuple[str, ...]
    dt: float
    time_from_start: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    spray_on: np.ndarray
    spray: dict = field(default_factory=dict)
    limits: dict = field(default_factory=dict)
    leaned: tuple = ()

    def __post_init__(self) -> None:
        for name in ("time_from_start", "positions", "velocities", "accelerations", "spray_on"):
            arr = np.array(getattr(self, name), dtype=bool if name == "spray_on" else float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "leaned", tuple(tuple(float(v) for v in iv) for iv in self.leaned))
        self.validate()

    def validate(self, source: str = "trajectory") -> None:
        """Raise ``BadInput`` unless the arrays agree in shape and the grid is fixed."""
        k, nq = len(self.time_from_start), len(self.joint_names)
        if k < 2:
            raise BadInput(source, f"need at least 2 samples, got {k}")
        for name in ("positions", "velocities", "accelerations"):
            arr = getattr(self, name)
            if arr.shape != (k, nq):
                raise BadInput(source, f"{name} must be ({k}, {nq}), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise BadInput(source, f"{name} must be finite")
        if self.spray_on.shape != (k,):
            raise BadInput(source, f"spray_on must have {k} entries")
        if not 0 < self.dt <= 0.02:
            raise BadInput(source, f"dt must be in (0, 0.02] s, got {self.dt}")
        if np.max(np.abs(np.diff(self.time_from_start) - self.dt)) > 1e-6:
            raise BadInput(source, "time_from_start must be a fixed grid of dt")
        for iv in self.leaned:
            if len(iv) != 3 or not all(np.isfinite(iv)) or not 0 <= iv[0] <= iv[1] or not 0 < iv[2] < 90:
                raise BadInput(source, f"leaned entries must be [start, end, lean_deg] with 0 <= start <= end "
                                       f"and 0 < lean_deg < 90, got {list(iv)}")

    @property
    def duration(self) -> float:
        """Total time [s]."""
        return float(self.time_from_start[-1])

    @property
    def spray_time(self) -> float:
        """Time with the spray on [s]."""
        return float(np.count_nonzero(self.spray_on) * self.dt)

    def then(self, other: JointTrajectory) -> JointTrajectory:
        """Join ``other`` after this trajectory; it must start at rest where this one ends.

        Same joints and ``dt``; ``other``'s first sample (this one's last) is not repeated, its
        ``leaned`` intervals are shifted in time; the spray block and limits are this one's.
        """
        if other.joint_names != self.joint_names or abs(other.dt - self.dt) > 1e-12:
            raise BadInput("trajectory", "can only join trajectories of the same joints and dt")
        if (np.max(np.abs(other.positions[0] - self.positions[-1])) > 1e-6
                or np.any(np.abs(self.velocities[-1]) > 1e-9) or np.any(np.abs(other.velocities[0]) > 1e-9)):
            raise BadInput("trajectory", "the second trajectory must start at rest where the first ends")
        t0 = float(self.time_from_start[-1])
        n = len(self.time_from_start) + len(other.time_from_start) - 1
        return JointTrajectory(
            self.joint_names, self.dt, np.arange(n) * self.dt,
            np.concatenate([self.positions, other.positions[1:]]),
            np.concatenate([self.velocities, other.velocities[1:]]),
            np.concatenate([self.accelerations, other.accelerations[1:]]),
            np.concatenate([self.spray_on, other.spray_on[1:]]), dict(self.spray), dict(self.limits),
            self.leaned + tuple((a + t0, b + t0, d) for a, b, d in other.leaned))

    def to_json(self) -> dict:
        """The trajectory.json object of ARCHITECTURE.md."""
        pts = [{"time_from_start": round(float(t), 6),
                "positions": [round(float(v), 7) for v in p],
                "velocities": [round(float(v), 7) for v in v_],
                "accelerations": [round(float(v), 6) for v in a],
                "spray_on": bool(s)}
               for t, p, v_, a, s in zip(self.time_from_start, self.positions, self.velocities,
                                         self.accelerations, self.spray_on, strict=True)]
        return {"joint_names": list(self.joint_names), "dt": self.dt, "points": pts,
                "spray": self.spray, "limits": self.limits, "leaned": [list(iv) for iv in self.leaned]}

    @classmethod
    def from_json(cls, obj: object, source: str = "trajectory.json") -> JointTrajectory:
        """Parse a trajectory.json object; ``BadInput`` naming ``source`` when malformed."""
        try:
            pts = obj["points"]
            traj = cls(tuple(obj["joint_names"]), float(obj["dt"]),
                       [p["time_from_start"] for p in pts], [p["positions"] for p in pts],
                       [p["velocities"] for p in pts], [p["accelerations"] for p in pts],
                       [p["spray_on"] for p in pts], obj.get("spray", {}), obj.get("limits", {}),
                       tuple(tuple(iv) for iv in obj.get("leaned", [])))
        except (KeyError, TypeError, ValueError) as e:
            raise BadInput(source, f"not a trajectory file: {type(e).__name__}: {e}") from e
        except BadInput as e:
            raise BadInput(source, e.reason) from e
        return traj

    def to_csv(self) -> str:
        """CSV: time, positions, velocities, accelerations per joint, spray_on."""
        names = self.joint_names
        head = ["time_from_start", *[f"{n}_pos" for n in names], *[f"{n}_vel" for n in names],
                *[f"{n}_acc" for n in names], "spray_on"]
        rows = [",".join(head)]
        for t, p, v, a, s in zip(self.time_from_start, self.positions, self.velocities,
                                 self.accelerations, self.spray_on, strict=True):
            rows.append(",".join([f"{t:.6f}", *(f"{x:.7f}" for x in p), *(f"{x:.7f}" for x in v),
                                  *(f"{x:.6f}" for x in a), "1" if s else "0"]))
        return "\n".join(rows) + "\n"
