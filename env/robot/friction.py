"""Joint friction: the URDF's viscous damping and, where a robot's data gives it, smoothed Coulomb friction.

Per joint, tau_f(qd) = b qd + A [sigma(alpha (qd + o)) - sigma(alpha o)], sigma the logistic
function: the viscous coefficient b is the URDF's ``<dynamics damping>`` (N m s/rad), the
sigmoid Gaz et al.'s model of the Panda's friction (amplitude A in N m, slope alpha in s/rad,
offset o in rad/s; zero at rest).  The motors supply it, so it is part of every torque the
plan is costed, limited and replayed with.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["JointFriction", "urdf_damping"]


@dataclass(frozen=True)
class JointFriction:
    """Friction per controlled joint (n,) each: ``viscous`` b, and the sigmoid's ``amplitude``,
    ``slope`` and ``offset``."""

    viscous: np.ndarray
    amplitude: np.ndarray
    slope: np.ndarray
    offset: np.ndarray

    @classmethod
    def none(cls, dof: int) -> JointFriction:
        zero = np.zeros(dof)
        return cls(zero, zero, zero, zero)

    @classmethod
    def of(cls, urdf: str, joints: Sequence[str], published: Mapping[str, Sequence[float]] | None = None,
           ) -> JointFriction:
        """The URDF's damping of ``joints`` and the published sigmoid (``amplitude``, ``slope``,
        ``offset`` per joint; none without)."""
        viscous = urdf_damping(urdf, joints)
        published = published or {}
        zero = np.zeros(len(joints))
        coulomb = (np.asarray(published.get(k, zero), dtype=float) for k in ("amplitude", "slope", "offset"))
        return cls(viscous, *coulomb)

    @property
    def any(self) -> bool:
        return bool(np.any(self.viscous) or np.any(self.amplitude))

    def torque(self, qd: np.ndarray) -> np.ndarray:
        """tau_f at joint rates qd (..., n)."""
        qd = np.asarray(qd, dtype=float)
        return self.viscous * qd + self.amplitude * (_sigmoid(self.slope * (qd + self.offset))
                                                     - _sigmoid(self.slope * self.offset))

    def as_dict(self) -> dict:
        return {"viscous_Nms_rad": self.viscous.tolist(), "coulomb_amplitude_Nm": self.amplitude.tolist(),
                "coulomb_slope_s_rad": self.slope.tolist(), "coulomb_offset_rad_s": self.offset.tolist()}


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # 1 / (1 + e^-x), without overflow


def urdf_damping(urdf: str, joints: Sequence[str]) -> np.ndarray:
    """Each named joint's ``<dynamics damping>`` (0 where it has none)."""
    by_name = {joint.get("name"): joint for joint in ET.fromstring(urdf).iter("joint")}
    out = []
    for name in joints:
        dynamics = by_name[name].find("dynamics")
        out.append(float(dynamics.get("damping", 0.0)) if dynamics is not None else 0.0)
    return np.asarray(out)
