"""The gymnasium environment, by gymnasium's own checker and by its contract."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import viapoint.env as env
from viapoint.env import ENV_IDS, Problem, make_vec


@pytest.fixture(scope="module")
def two_link_env():
    environment = gym.make("viapoint/TwoLinkPlanar-v0", render_mode="rgb_array")
    yield environment
    environment.close()


@pytest.mark.filterwarnings("ignore:.*not having a spec")
@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_gymnasium_env_checker_passes(env_id):
    """With the render check on rgb_array; "human" needs a display (tests/ui/test_gui.py)."""
    environment = gym.make(env_id, render_mode="rgb_array")
    try:
        environment.unwrapped.spec = None  # else the checker also makes one per render mode
        check_env(environment.unwrapped, skip_render_check=False)
    finally:
        environment.close()


def test_one_step_episode_and_types(two_link_env):
    observation, info = two_link_env.reset(seed=0)
    assert observation.dtype == np.float32 and observation in two_link_env.observation_space
    assert info["initial_action"] in two_link_env.action_space
    observation, reward, terminated, truncated, info = two_link_env.step(two_link_env.action_space.sample())
    assert terminated is True and truncated is False
    assert isinstance(reward, float)
    assert set(info["criteria"]) == {"obstacle", "time", "power", "position"}
    assert reward == pytest.approx(-info["metrics"]["objective"])


def test_same_seed_and_action_give_identical_results(two_link_env):
    action = np.linspace(-0.5, 0.5, two_link_env.action_space.shape[0]).astype(np.float32)
    outcomes = []
    for _ in range(2):
        two_link_env.reset(seed=11)
        outcomes.append(two_link_env.step(action))
    assert outcomes[0][1] == outcomes[1][1]
    assert outcomes[0][4] == outcomes[1][4]


def test_initial_action_reproduces_the_problem_core():
    environment = gym.make("viapoint/Elbow3R-v0")
    try:
        _, info = environment.reset(seed=0)
        _, reward, *_, step_info = environment.step(info["initial_action"])
        with Problem("paper-elbow", variant="test2") as problem:
            direct = problem.evaluate(problem.initial_x)
        assert reward == pytest.approx(-direct.objective, rel=1e-6)
        assert step_info["metrics"]["energy_J"] == pytest.approx(direct.metrics["energy_J"], rel=1e-6)
        assert step_info["metrics"]["clearance_m"] == pytest.approx(direct.metrics["clearance_m"], abs=1e-7)
    finally:
        environment.close()


def test_randomised_obstacles_are_reproducible_by_seed():
    environment = gym.make("viapoint/PathPlanning-v0", scenario="paper-elbow", obstacle_spread=0.2)
    try:
        first = environment.reset(seed=3)[0]
        again = environment.reset(seed=3)[0]
        other = environment.reset(seed=4)[0]
        np.testing.assert_array_equal(first, again)
        assert not np.array_equal(first, other)
        nominal = np.array([1.65, 0.0, 1.5])
        moved = first[3 + 3 + 1 : 3 + 3 + 4]  # first obstacle's centre
        assert np.all(np.abs(moved - nominal) <= 0.2) and np.any(moved != nominal)
    finally:
        environment.close()


def test_randomised_goal_replans_the_initial_trajectory():
    environment = gym.make("viapoint/PathPlanning-v0", scenario="paper-two-link", goal_spread=0.3)
    try:
        observation, info = environment.reset(seed=5)
        goal = observation[2:5]
        assert abs(goal[2]) == 0.0  # a planar arm keeps its goal in the plane
        problem = environment.unwrapped.problem
        end = problem.end_effector(problem.layout.split(problem.layout.decode(info["initial_action"]))[3])
        np.testing.assert_allclose(end, goal, atol=1e-5)
    finally:
        environment.close()


def test_random_actions_never_give_non_finite_rewards(two_link_env):
    two_link_env.reset(seed=0)
    two_link_env.action_space.seed(0)
    rewards = [two_link_env.unwrapped.reward(two_link_env.action_space.sample()) for _ in range(1500)]
    assert np.all(np.isfinite(rewards))


def test_an_episode_is_one_step_and_reward_scores_without_ending_it(two_link_env):
    """gymnasium's contract: after terminated=True only reset() goes on; reward(action) scores
    more actions on the same task (what step would give) and ends nothing."""
    two_link_env.reset(seed=0)
    action = two_link_env.unwrapped.initial_action()
    before = [two_link_env.unwrapped.reward(action) for _ in range(3)]
    _, reward, terminated, *_ = two_link_env.step(action)
    assert terminated and before == [reward] * 3
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        two_link_env.step(action)
    assert two_link_env.unwrapped.reward(action) == reward  # the task is still there to score
    two_link_env.reset(seed=0)
    assert two_link_env.step(action)[1] == reward


def test_non_finite_action_scores_infeasible(two_link_env):
    two_link_env.reset(seed=0)
    action = np.full(two_link_env.action_space.shape, np.nan, dtype=np.float32)
    _, reward, terminated, _, info = two_link_env.step(action)
    assert reward == -env.INFEASIBLE_COST and terminated and "infeasible" in info


def test_render_is_not_blank(two_link_env):
    two_link_env.reset(seed=0)
    two_link_env.step(two_link_env.unwrapped.initial_action())
    frame = two_link_env.render()
    assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8
    background = np.median(frame.reshape(-1, 3), axis=0)
    differs = np.any(np.abs(frame.astype(int) - background) > 40, axis=2)
    assert 0.01 < differs.mean() < 0.9  # robot pixels stand out from the background


def test_a_render_shows_the_whole_robot():
    """The camera fits every link's box, not the joint origins: no robot pixel (the ghosts
    are blue) touches the image's edge, and the robot fills a fair part of the frame."""
    environment = gym.make("viapoint/PandaReach-v0", render_mode="rgb_array")
    try:
        environment.reset(seed=0)
        frame = environment.render().astype(int)
    finally:
        environment.close()
    robot = (frame[..., 2] > frame[..., 0] + 40) & (frame[..., 2] > 90)
    edges = np.concatenate([robot[0], robot[-1], robot[:, 0], robot[:, -1]])
    assert not edges.any()
    rows, columns = np.nonzero(robot)
    assert np.ptp(rows) > 0.5 * frame.shape[0] or np.ptp(columns) > 0.5 * frame.shape[1]


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_env_batch_equals_one_by_one(two_link_env, mode):
    vector = make_vec("viapoint/TwoLinkPlanar-v0", 2, vectorization_mode=mode)
    try:
        vector.reset(seed=1)
        rng = np.random.default_rng(0)
        actions = rng.uniform(-1, 1, size=(2, two_link_env.action_space.shape[0])).astype(np.float32)
        _, rewards, terminated, truncated, _ = vector.step(actions)
        _, rewards_again, *_ = vector.step(actions)  # same-step autoreset: no wasted step
    finally:
        vector.close()
    single = []
    for action in actions:
        two_link_env.reset(seed=1)
        single.append(two_link_env.step(action)[1])
    np.testing.assert_allclose(rewards, single, rtol=1e-12)
    np.testing.assert_allclose(rewards_again, single, rtol=1e-12)
    assert terminated.all() and not truncated.any()


def test_env_pickles_and_closes_twice(two_link_env):
    clone = pickle.loads(pickle.dumps(two_link_env.unwrapped))
    action = two_link_env.unwrapped.initial_action()
    two_link_env.reset(seed=0)
    clone.reset(seed=0)
    assert clone.step(action)[1] == two_link_env.step(action)[1]
    clone.close()
    clone.close()


def test_metadata_is_shared_not_mutated():
    a, b = gym.make("viapoint/TwoLinkPlanar-v0"), gym.make("viapoint/Elbow3R-v0")
    try:
        assert a.unwrapped.metadata is b.unwrapped.metadata
        assert a.unwrapped.metadata["render_modes"] == ["rgb_array", "human"]
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"scenario": "nowhere"}, "scenario"),
        ({"via_points": -1}, "via_points"),
        ({"weights": {"comfort": 1.0}}, "weights"),
        ({"weights": {"time": -1.0}}, "weights.time"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"obstacle_spread": -0.1}, "obstacle_spread"),
        ({"reward": "exp"}, "reward"),
    ],
)
def test_bad_kwargs_name_the_argument(kwargs, argument):
    with pytest.raises(ValueError, match=argument):
        gym.make("viapoint/PathPlanning-v0", **kwargs)


def test_readme_example_runs():
    import runpy
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "env_cmaes.py"
    namespace = runpy.run_path(str(example))
    assert namespace["reward"] > -10.0  # from an initial cost of ~790: collision-free and on target
    assert namespace["info"]["metrics"]["clearance_m"] > 0


def test_the_log_reward_is_bounded_and_orders_actions_as_the_cost_does():
    """reward="log" gives -log(1 + f) of the same cost: random actions on the iiwa, whose costs
    span orders of magnitude, score within [-log(1 + 1e15), 0], in the same order; a broken
    action scores the bound, and the native vector env gives the same rewards."""
    plain = gym.make("viapoint/IiwaReach-v0")
    logged = gym.make("viapoint/IiwaReach-v0", reward="log")
    try:
        plain.reset(seed=0)
        logged.reset(seed=0)
        rng = np.random.default_rng(1)
        actions = rng.uniform(-1, 1, size=(40, *plain.action_space.shape))
        costs = -np.array([plain.unwrapped.reward(a) for a in actions])
        rewards = np.array([logged.unwrapped.reward(a) for a in actions])
        assert costs.max() / costs.min() > 100  # a wide span of costs
        np.testing.assert_allclose(rewards, -np.log1p(costs), rtol=1e-12)
        assert np.all((rewards <= 0) & (rewards >= -np.log1p(env.INFEASIBLE_COST)))
        np.testing.assert_array_equal(np.argsort(rewards), np.argsort(-costs))
        assert logged.step(np.full(actions.shape[1], np.nan))[1] == pytest.approx(-np.log1p(env.INFEASIBLE_COST))
        vector = make_vec("viapoint/IiwaReach-v0", 4, vectorization_mode="vector_entry_point", reward="log")
        try:
            vector.reset(seed=0)
            np.testing.assert_allclose(vector.step(actions[:4])[1], rewards[:4], rtol=1e-12)
        finally:
            vector.close()
    finally:
        plain.close()
        logged.close()


def test_an_action_outside_the_box_is_scored_clipped_with_a_warning(two_link_env):
    two_link_env.reset(seed=0)
    action = two_link_env.unwrapped.initial_action()
    beyond = action.copy()
    beyond[0] = 5.0
    clipped = np.clip(beyond, -1.0, 1.0)
    with pytest.warns(UserWarning, match="outside the action space"):
        reward = two_link_env.step(beyond)[1]
    assert reward == two_link_env.unwrapped.reward(clipped)


@pytest.mark.parametrize(("scenario", "reward"), [("paper-two-link", "cost"), ("iiwa-reach", "cost"),
                                                  ("paper-two-link", "log")])
def test_reward_gradient_is_the_derivative_of_the_reward(scenario, reward):
    """On an episode whose goal and obstacles were drawn (the task's own references too)."""
    environment = gym.make("viapoint/PathPlanning-v0", scenario=scenario, obstacle_spread=0.05, goal_spread=0.05,
                           reward=reward)
    env = environment.unwrapped
    try:
        env.reset(seed=3)
        assert not np.allclose(env.task.goal, env.problem.goal)  # the episode's own task, not the nominal
        assert not np.allclose(env.task.centres, env.problem.obstacle_centres())
        rng = np.random.default_rng(0)
        action = np.clip(env.initial_action() + 0.05 * rng.normal(size=env.action_space.shape), -0.95, 0.95)
        gradient = env.reward_gradient(action)
        h = 1e-5
        reference = np.empty_like(gradient)
        for i in range(action.size):
            e = np.zeros_like(action)
            e[i] = 1.0

            def central(step, e=e):
                return (env.reward(action + step * e) - env.reward(action - step * e)) / (2 * step)

            reference[i] = (4 * central(h / 2) - central(h)) / 3
        np.testing.assert_allclose(gradient, reference, rtol=0, atol=1e-5 * np.abs(reference).max())
        beyond = action.copy()
        beyond[0] = 1.5  # clipped to the box: the reward does not move with it
        assert env.reward_gradient(beyond)[0] == 0.0
        with pytest.raises(ValueError, match="action"):
            env.reward_gradient(np.full(action.size, np.nan))
    finally:
        environment.close()
