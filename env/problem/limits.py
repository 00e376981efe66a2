"""The actuator limits a problem applies, and where each comes from.

Per quantity (``QUANTITIES``) the first of: the variant's ``<quantity>_limits``, the
scenario's, the robot's published data (``robot/data/<name>.yaml``, which also writes
the velocity and torque limits into the URDF PyBullet loads), the URDF's own
``<limit velocity=… effort=…>``; else the quantity is unlimited.  Joint position limits
are the URDF's and are not listed here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from viapoint.env.problem.scenario import ScenarioError

__all__ = ["QUANTITIES", "UNITS", "ActuatorLimits", "resolve_limits"]

QUANTITIES = ("velocity", "acceleration", "jerk", "torque")
UNITS = {"velocity": "rad/s", "acceleration": "rad/s^2", "jerk": "rad/s^3", "torque": "N m"}


@dataclass(frozen=True)
class ActuatorLimits:
    """Symmetric limits per planned joint (``values[q]``: (n,) or None) and their ``sources``."""

    values: dict[str, np.ndarray | None]
    sources: dict[str, str | None]

    def __getitem__(self, quantity: str) -> np.ndarray | None:
        return self.values[quantity]

    def applied(self) -> list[str]:
        """The limited quantities, in ``QUANTITIES`` order."""
        return [q for q in QUANTITIES if self.values[q] is not None]

    def as_dict(self) -> dict:
        """Per quantity: the values, their unit and source (``None`` for an unlimited one)."""
        return {q: None if self.values[q] is None else
                {"values": self.values[q].tolist(), "unit": UNITS[q], "source": self.sources[q]}
                for q in QUANTITIES}


def resolve_limits(dof: int, variant_name: str | None, variant, scenario, published: dict, published_source: str,
                   urdf_limits: dict, urdf_name: str) -> ActuatorLimits:
    """The limits a problem applies (see the module docstring).

    Args:
        dof: The number of planned joints.
        variant_name, variant: The chosen variant (None: none) and its name, for the sources.
        scenario: The scenario.
        published: The robot data file's limits (``RobotSpec.published_limits``) and
            ``published_source`` what they come from.
        urdf_limits: The URDF's ``velocity`` and ``torque`` (None where it has none) and
            ``urdf_name`` its file.

    Raises:
        ScenarioError: If a given list does not have one entry per joint.
    """
    values, sources = {}, {}
    for quantity in QUANTITIES:
        field = f"{quantity}_limits"
        candidates = (
            (getattr(variant, field, None), f"scenario: variants.{variant_name}.{field}"),
            (getattr(scenario, field), f"scenario: {field}"),
            (published.get(quantity), f"robot data: {published_source}"),
            (urdf_limits.get(quantity), f"URDF: {urdf_name}"),
        )
        value, source = next(((v, s) for v, s in candidates if v is not None), (None, None))
        if value is not None and len(value) != dof:
            raise ScenarioError(f"{source.split(': ', 1)[1]}: needs {dof} entries (one per joint), "
                                     f"got {len(value)}")
        values[quantity] = None if value is None else np.asarray(value, dtype=float)
        sources[quantity] = source
    return ActuatorLimits(values, sources)
