"""The native vector env against n single envs (SyncVectorEnv with same-step autoreset)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from viapoint.env import make_vec
from viapoint.env.envs.vector_env import PathPlanningVectorEnv


def assert_same(a, b, path="info"):
    """Recursive equality of gymnasium info dicts (arrays, masks and object arrays, dtypes included)."""
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys differ: {set(a) ^ set(b)}"
        for key in a:
            assert_same(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert isinstance(b, np.ndarray) and b.dtype == object, path
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=path)
    else:
        np.testing.assert_array_equal(a, b, err_msg=path)
        assert np.asarray(a).dtype == np.asarray(b).dtype, path


@pytest.mark.parametrize("kwargs", [{}, pytest.param({"obstacle_spread": 0.1, "goal_spread": 0.2},
                                                     marks=pytest.mark.slow)])
def test_native_vector_env_equals_n_single_envs(kwargs):
    native = gym.make_vec("viapoint/TwoLinkPlanar-v0", 5, **kwargs)
    sync = make_vec("viapoint/TwoLinkPlanar-v0", 5, "sync", **kwargs)
    try:
        assert isinstance(native.unwrapped, PathPlanningVectorEnv)  # plain make_vec gives the native one
        first, second = native.reset(seed=3), sync.reset(seed=3)
        np.testing.assert_array_equal(first[0], second[0])
        assert_same(first[1], second[1])
        rng = np.random.default_rng(0)
        for _ in range(3):
            actions = rng.uniform(-1, 1, native.action_space.shape).astype(np.float32)
            ours, theirs = native.step(actions), sync.step(actions)
            for x, y in zip(ours[:4], theirs[:4], strict=True):
                np.testing.assert_array_equal(x, y)
            assert_same(ours[4], theirs[4])
            assert ours[2].all() and not ours[3].any()
            assert np.all(ours[1] < 0)  # every step scores: no reset steps with reward 0
    finally:
        native.close()
        sync.close()


def test_vector_info_layout_is_documented():
    """The README's example of where things are in a vector env's info."""
    vector = gym.make_vec("viapoint/Elbow3R-v0", 3)
    try:
        _, info = vector.reset(seed=0)
        _, rewards, *_, info = vector.step(info["initial_action"])
        metrics = info["final_info"]["metrics"]
        np.testing.assert_allclose(rewards, -metrics["objective"])
        assert metrics["clearance_m"].shape == (3,) and info["initial_action"].shape == (3, 8)
    finally:
        vector.close()


def test_bad_vector_actions_are_refused():
    vector = gym.make_vec("viapoint/TwoLinkPlanar-v0", 2)
    try:
        vector.reset(seed=0)
        with pytest.raises(ValueError, match=r"expected shape \(2, 6\)"):
            vector.step(np.zeros((3, 6)))
        with pytest.raises(ValueError, match="num_envs"):
            PathPlanningVectorEnv(0)
    finally:
        vector.close()
