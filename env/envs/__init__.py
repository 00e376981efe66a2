"""The gymnasium face: the environment, its native vector form, tasks and registration."""

from viapoint.env.envs.path_env import PathPlanningEnv
from viapoint.env.envs.registration import ENV_IDS, make_vec, register_envs
from viapoint.env.envs.vector_env import PathPlanningVectorEnv

__all__ = ["ENV_IDS", "PathPlanningEnv", "PathPlanningVectorEnv", "make_vec", "register_envs"]
