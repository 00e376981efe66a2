"""Gymnasium ids of the viapoint environments, registered on ``import viapoint``.

Each id has the single env (``make_env``) as its entry point and the native vector
env as its ``vector_entry_point``, so ``gymnasium.make_vec(id, n)`` scores all n
actions in one batched evaluation.  (Gymnasium 1.x reads no plugin entry points;
``gymnasium.make("viapoint:viapoint/TwoLinkPlanar-v0")`` imports viapoint first.)
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium.vector import AutoresetMode

__all__ = ["ENV_IDS", "make_vec", "register_envs"]

ENTRY_POINT = "viapoint.env.envs.path_env:make_env"
VECTOR_ENTRY_POINT = "viapoint.env.envs.vector_env:make_vector_env"

#: id -> default keyword arguments (any of them can be overridden in ``gym.make``).
ENV_IDS: dict[str, dict] = {
    "viapoint/PathPlanning-v0": {},
    "viapoint/TwoLinkPlanar-v0": {"scenario": "paper-two-link", "variant": "test2"},
    "viapoint/Elbow3R-v0": {"scenario": "paper-elbow", "variant": "test2"},
    "viapoint/IiwaReach-v0": {"scenario": "iiwa-reach", "variant": "balanced"},
    "viapoint/PandaReach-v0": {"scenario": "panda-shelf", "variant": "balanced"},
    "viapoint/PandaTable-v0": {"scenario": "panda-table", "variant": "balanced"},
    "viapoint/PandaCan-v0": {"scenario": "panda-can", "variant": "balanced"},
}


def register_envs() -> None:
    """Register every id once (importing twice does not warn)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT, kwargs=kwargs,
                         disable_env_checker=False)


def make_vec(env_id: str, num_envs: int, vectorization_mode: str = "vector_entry_point",
             **kwargs) -> gym.vector.VectorEnv:
    """``gym.make_vec``: the native vector env by default; ``"sync"`` and ``"async"`` get
    same-step autoreset, so that a one-step env wastes no steps on resets there either."""
    vector_kwargs = {} if vectorization_mode == "vector_entry_point" else {"autoreset_mode": AutoresetMode.SAME_STEP}
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=vectorization_mode,
                        vector_kwargs=vector_kwargs, **kwargs)
