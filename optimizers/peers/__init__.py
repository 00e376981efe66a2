"""Peers: other tools' planners run on viapoint's problems, their plans judged as viapoint's.

``ompl:NAME`` is OMPL's planner NAME (``ompl``), ``drake:kto`` Drake's kinematic trajectory
optimisation (``drake``, on the scene of ``drake_scene``); each peer's answer is a viapoint
plan (``motion``), so its result, verdict and metrics are every optimiser's. The wheels are
the ``peers`` extra.
"""

from viapoint.optimizers.peers.drake import DRAKE_PLANNERS, DrakeOptions, check_drake, plan_kto, run_drake
from viapoint.optimizers.peers.motion import PeerMotion, path_clearance, peer_design
from viapoint.optimizers.peers.ompl import OMPL_PLANNERS, OMPLOptions, check_planner, plan_path, run_ompl

__all__ = ["DRAKE_PLANNERS", "OMPL_PLANNERS", "DrakeOptions", "OMPLOptions", "PeerMotion", "check_drake",
           "check_planner", "path_clearance", "peer_design", "plan_kto", "plan_path", "run_drake", "run_ompl"]
