"""The record of one wrap: :class:`WrapResult`."""

import dataclasses

import numpy as np

from ..sensing.skin import Contacts
from .planes import WrapPlane


@dataclasses.dataclass
class WrapResult:
    """What one wrap produced; everything in the world frame, SI units.

    Attributes
    ----------
    plane : WrapPlane
    status : str
        ``complete`` or ``partial``.
    reason : str
        Why the wrap ended.
    initial_config, final_config : ndarray, shape (n, 3)
    trajectory : ndarray, shape (k, n, 3)
        Every configuration the arm passed through, initial first, final last.
    contacts : Contacts
        Every distinct contact made during the wrap (one per taxel spacing, the final
        configuration's all kept), each with the trajectory step it was made in.
    arm_points : ndarray, shape (a, 3)
        Backbone samples of the final configuration.
    enclosing_steps, advancing_steps : int
    queries : int
        Taxel distance queries made (collision detection work).
    time_ms : float
        Wall time of planning and collision detection.
    swept_points : ndarray, shape (p, 3), optional
        Free space the arm swept (m): backbone samples of every configuration of the
        trajectory, one per 1 cm voxel (:func:`posecom.sensing.skin.swept_points`).
    turn : dict, optional
        The turntable's angle (rad), axis (m) and the robot's plane index of a wrap mapped
        into the object frame (:mod:`posecom.simulator.turntable`); written as ``plane.turn``.
    """

    plane: WrapPlane
    status: str
    reason: str
    initial_config: np.ndarray
    final_config: np.ndarray
    trajectory: np.ndarray
    contacts: Contacts
    arm_points: np.ndarray
    enclosing_steps: int
    advancing_steps: int
    queries: int
    time_ms: float
    swept_points: np.ndarray | None = None
    turn: dict | None = None

    @property
    def complete(self):
        return self.status == "complete"

    @classmethod
    def from_dict(cls, record, plane):
        """The wrap a :meth:`to_dict` record holds, on ``plane`` (the record's own: the
        caller matches them), exactly: JSON keeps every float to the bit.

        Parameters
        ----------
        record : dict
            One of ``wraps.json``'s ``wraps`` (docs/wraps-json.md).
        plane : WrapPlane

        Returns
        -------
        WrapResult
        """
        arrays = {k: np.asarray(record[k], dtype=np.float64)
                  for k in ("initial_config", "final_config", "trajectory", "arm_points")}
        swept = record.get("swept_points")
        return cls(plane, record["status"], record["reason"], arrays["initial_config"],
                   arrays["final_config"], arrays["trajectory"],
                   Contacts.from_list(record["contacts"]), arrays["arm_points"].reshape(-1, 3),
                   int(record["enclosing_steps"]), int(record["advancing_steps"]),
                   int(record["queries"]), float(record["time_ms"]),
                   None if swept is None else np.asarray(swept, float).reshape(-1, 3),
                   record["plane"].get("turn"))

    def to_dict(self):
        plane = {"index": self.plane.index, "tilt": self.plane.tilt,
                 "normal": self.plane.normal.tolist(), "point": self.plane.origin.tolist()}
        if self.turn is not None:
            plane["turn"] = dict(self.turn)
        return {
            "plane": plane,
            "direction": self.plane.direction,
            "status": self.status,
            "reason": self.reason,
            "initial_config": self.initial_config.tolist(),
            "final_config": self.final_config.tolist(),
            "trajectory": self.trajectory.tolist(),
            "contacts": self.contacts.to_list(),
            "arm_points": self.arm_points.tolist(),
            **({} if self.swept_points is None
               else {"swept_points": self.swept_points.tolist()}),
            "enclosing_steps": self.enclosing_steps,
            "advancing_steps": self.advancing_steps,
            "queries": self.queries,
            "time_ms": self.time_ms,
        }
