"""Peers: other tools' planners run on viapoint's problems, their plans judged as viapoint's.

``ompl:NAME`` is OMPL's planner NAME (``ompl``); each peer's answer is a viapoint plan
(``motion``), so its result, verdict and metrics are every optimiser's. The wheels are the
``peers`` extra.
"""

from viapoint.optimizers.peers.motion import PeerMotion, path_clearance, peer_design
from viapoint.optimizers.peers.ompl import OMPL_PLANNERS, OMPLOptions, check_planner, plan_path, run_ompl

__all__ = ["OMPL_PLANNERS", "OMPLOptions", "PeerMotion", "check_planner", "path_clearance", "peer_design",
           "plan_path", "run_ompl"]
