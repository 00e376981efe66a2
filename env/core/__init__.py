"""The compiled evaluation and its adjoint, as a ``Model`` built once and a ``Data`` per call.

``evaluate`` samples a batch of splines (kinematics, distances, dynamics);
``adjoint`` runs one candidate in reverse; ``evaluator.TrajectoryEvaluator`` packs
a scene into the kernels' structures and is what the rest of the package calls.
"""

from viapoint.env.core.cache import key_cache_to_sources

key_cache_to_sources()  # before any kernel module is imported

from viapoint.env.core.evaluator import RawBatch, TrajectoryEvaluator  # noqa: E402
from viapoint.env.core.structures import Adjoint, Data, Model, Obstacles, Spline, Splines  # noqa: E402

__all__ = ["Adjoint", "Data", "Model", "Obstacles", "RawBatch", "Spline", "Splines", "TrajectoryEvaluator"]
